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

Tests that read the real third-party data carry the ``requires_data`` mark. Without a data root
they are skipped with one reason that says how to get it; with ``JAXPOSE_REQUIRE_DATA=1`` (CI) a
missing data root fails them instead, so a run can never pass by skipping them.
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


NO_DATA_REASON = "no data root: run `jaxpose data fetch` or set JAXPOSE_DATA"


def pytest_configure(config):
    # pytest-xdist registers the mark too; without it (``-p no:xdist``) the mark does nothing
    config.addinivalue_line("markers", "xdist_group(name): run these tests in one xdist worker")


def _missing_data_root() -> str | None:
    """Why there is no data root (the lookup's message), or ``None`` when there is one."""
    from jaxpose.data import data_root

    try:
        data_root()
    except FileNotFoundError as err:
        return str(err)
    return None


def pytest_collection_modifyitems(items):
    """A test with no ``xdist_group`` mark joins its module's group (one work unit per module).
    Without a data root, ``requires_data`` tests get a skip mark (reported at the test), unless
    ``JAXPOSE_REQUIRE_DATA=1``: then :func:`pytest_runtest_setup` fails them."""
    missing = None
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
        if item.get_closest_marker("requires_data") is not None:
            missing = missing or _missing_data_root()
            if missing and os.environ.get("JAXPOSE_REQUIRE_DATA") != "1":
                item.add_marker(pytest.mark.skip(reason=NO_DATA_REASON))


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """Under ``JAXPOSE_REQUIRE_DATA=1`` a ``requires_data`` test without a data root is an error,
    raised before its fixtures try to read the data."""
    if os.environ.get("JAXPOSE_REQUIRE_DATA") == "1" and item.get_closest_marker("requires_data"):
        missing = _missing_data_root()
        if missing:
            pytest.fail(f"JAXPOSE_REQUIRE_DATA=1 but {missing}", pytrace=False)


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
