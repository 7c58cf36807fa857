"""Hypothesis profiles for the fuzz tests (property-based tests at riskmap's boundaries).

``ci`` (the default): deadline off (numba compiles on first use; CI machines are slow), a modest
number of examples, derandomized (the same examples every run: a failure reproduces) and no
example database on disk. ``thorough``: many more examples, random, for a local hunt:
``HYPOTHESIS_PROFILE=thorough pytest tests/fuzz``.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    deadline=None,
    max_examples=30,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "thorough",
    deadline=None,
    max_examples=1000,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
