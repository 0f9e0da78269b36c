"""Shared pytest configuration.

Tests run in float32, the library default. Hypothesis profiles keep property tests quick on 2 CPUs.

One persistent compilation cache serves the whole run: the controller creates it before the
xdist workers start, and they and the notebook kernels they launch inherit it through
``JAX_COMPILATION_CACHE_DIR``. A program that several tests compile in different processes (the
assembly registration programs of the demo, the parser tests and the notebook, say) is then
compiled once per run, not once per process. It is removed when the run ends; a cache dir given
by the environment is used as it is and kept.

Distribution over xdist workers (``--dist loadgroup``, the README test command): each module is one
work unit, so its module fixtures and the programs its tests compile are made in one worker, not
in both. Tests of several modules that compile the same programs join one named group and run one
after the other in one process, where the later ones find the programs compiled: group
``assembly_programs`` holds those that score the 240 x 320 test-world videos with 8 rotation
starts (the score cache, the parser, the demo, the assembly notebook).
"""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _run_cache = tempfile.mkdtemp(prefix="jaxpose-tests-xla-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _run_cache
    atexit.register(shutil.rmtree, _run_cache, ignore_errors=True)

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


def pytest_configure(config):
    # pytest-xdist registers the mark too; without it (``-p no:xdist``) the mark does nothing
    config.addinivalue_line("markers", "xdist_group(name): run these tests in one xdist worker")


def pytest_collection_modifyitems(items):
    """A test with no ``xdist_group`` mark joins its module's group (one work unit per module)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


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
