from experiments.cliff_checks.main import main

main()
