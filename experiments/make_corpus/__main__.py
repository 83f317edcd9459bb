from experiments.make_corpus.main import main

main()
