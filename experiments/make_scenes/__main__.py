from experiments.make_scenes.main import main

main()
