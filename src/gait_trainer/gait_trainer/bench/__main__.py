"""``python -m gait_trainer.bench``: see :mod:`gait_trainer.bench.report`."""
import sys

from .report import main

sys.exit(main())
