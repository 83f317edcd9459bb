from experiments.train_corpus.main import main

main()
