import sys

from bff_jax.app.cli import main

sys.exit(main())
