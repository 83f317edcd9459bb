from benchmarks.bench.main import main

main()
