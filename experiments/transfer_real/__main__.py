from experiments.transfer_real.main import main

main()
