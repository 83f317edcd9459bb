from experiments.train_atc.main import main

main()
