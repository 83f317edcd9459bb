from experiments.predict_thor3.main import main

main()
