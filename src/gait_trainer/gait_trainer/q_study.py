"""``python -m gait_trainer.q_study``: online runs over many seeds; see
:mod:`gait_trainer.studies.q_study`."""
import sys

from .studies.q_study import main

if __name__ == "__main__":
    sys.exit(main())
