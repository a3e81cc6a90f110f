"""Suite-wide settings: property tests draw the same examples on every run.

A randomised property test can fail on the one run that happens to draw a rare
example, which throws away a good submission for luck. The suite runs Hypothesis
derandomised (its examples are a function of the test), with no example database and
no per-example deadline (a shared machine's speed is not a property of the code).
``HYPOTHESIS_PROFILE=explore`` draws fresh random examples on every run (and keeps
failing ones in ``.hypothesis/``), for a fuzzing session by hand:
``HYPOTHESIS_PROFILE=explore .venv/bin/python -m pytest tests/test_properties_*.py``.
"""

import os

from hypothesis import settings

settings.register_profile("suite", derandomize=True, database=None, deadline=None)
settings.register_profile("explore", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "suite"))
