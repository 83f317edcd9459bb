from experiments.score_priors.main import main

main()
