"""Shared test configuration: hypothesis profiles.

``HYPOTHESIS_PROFILE=nightly`` runs the heavy sweeps (also selected by ``-m nightly``).
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile(
    "nightly", max_examples=20_000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# The compiled lockstep kernel on one thread unless a test asks for more (the suite runs with
# pytest-xdist's two workers on two cores; tests/test_sim_lockstep_kernel_threads.py uses 2).
os.environ.setdefault("HCBF_QP_THREADS", "1")
