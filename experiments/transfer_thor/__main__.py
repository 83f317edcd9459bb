from experiments.transfer_thor.main import main

main()
