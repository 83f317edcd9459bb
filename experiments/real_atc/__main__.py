from experiments.real_atc.main import main

main()
