"""Shared pytest configuration.

Tests run in float32, the library default. Hypothesis profiles keep property tests quick on 2 CPUs.
"""

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "jaxpose",
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("jaxpose")
