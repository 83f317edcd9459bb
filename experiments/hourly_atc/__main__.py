from experiments.hourly_atc.main import main

main()
