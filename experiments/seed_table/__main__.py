from experiments.seed_table.main import main

main()
