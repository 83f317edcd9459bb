from experiments.transfer_kth.main import main

main()
