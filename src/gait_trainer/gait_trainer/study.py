"""``python -m gait_trainer.study``: the GA over many seeds; see :mod:`gait_trainer.studies.ga_study`."""
import sys

from .studies.ga_study import main

if __name__ == "__main__":
    sys.exit(main())
