"""``python -m gait_trainer.bag info|reindex BAG``: see :mod:`gait_trainer.bags.cli`."""
import sys

from .bags.cli import main

if __name__ == "__main__":
    sys.exit(main())
