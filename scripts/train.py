"""Train on the paper's conditions and write a run directory. ``python scripts/train.py --help``."""

import sys

from musclerl.cli import main

if __name__ == "__main__":
    sys.exit(main())
