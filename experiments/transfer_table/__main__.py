from experiments.transfer_table.main import main

main()
