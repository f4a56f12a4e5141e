import sys

from morpholander_jax.cli import main

sys.exit(main())
