import sys

from bff_jax.cli import main

sys.exit(main())
