from experiments.transfer_eth.main import main

main()
