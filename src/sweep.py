"""``python src/sweep.py ...``: the ``bevlab-sweep`` console script from a checkout (see
``bevlab.cli.sweep``)."""

import sys

from bevlab.cli.sweep import main

if __name__ == "__main__":
    sys.exit(main())
