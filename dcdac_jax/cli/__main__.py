"""``python -m dcdac_jax.cli``: the ``dcdac`` console script."""

import sys

from dcdac_jax.cli import main

sys.exit(main())
