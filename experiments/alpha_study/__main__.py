from experiments.alpha_study.main import main

main()
