from experiments.ship_priors.main import main

main()
