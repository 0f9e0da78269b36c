"""Shared pytest configuration.

Tests run in float32, the library default. Hypothesis profiles keep property tests quick on 2 CPUs.
"""

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")

import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "jaxpose",
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=True,
)
settings.load_profile("jaxpose")


@pytest.fixture
def trace_counter(monkeypatch):
    """Count how often private kernels are traced (compile-count guards, STYLE.md section 6).

    ``count(module, *names)`` wraps each named function of ``module`` for the rest of the test
    and returns the list that receives one name per trace (a Python side effect only runs when
    JAX traces, not when it replays a compiled call).
    """

    def count(module, *names):
        traces: list[str] = []
        for name in names:
            original = getattr(module, name)

            def counting(*args, _original=original, _name=name, **kwargs):
                traces.append(_name)
                return _original(*args, **kwargs)

            monkeypatch.setattr(module, name, counting)
        return traces

    return count
