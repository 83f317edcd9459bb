from experiments.effective_alpha.main import main

main()
