from experiments.realism.main import main

main()
