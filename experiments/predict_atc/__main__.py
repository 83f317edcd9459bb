from experiments.predict_atc.main import main

main()
