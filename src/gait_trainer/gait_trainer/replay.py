"""``python -m gait_trainer.replay BAG``: see :mod:`gait_trainer.bags.player`."""
import sys

from .bags.player import main

if __name__ == "__main__":
    sys.exit(main())
