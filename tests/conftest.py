"""Shared pytest configuration.

Tests run in float32, the library default. Hypothesis profiles keep property tests quick on 2 CPUs.

One persistent compilation cache serves every run: ``$JAXPOSE_CACHE/xla-tests`` (default
``~/.cache/jaxpose/xla-tests``), or ``JAX_COMPILATION_CACHE_DIR`` when the environment sets it.
The controller sets it before the xdist workers start, and they and the notebook kernels they
launch inherit it. A program that several tests compile in different processes (the assembly
registration programs of the parser tests and the notebook, say) is compiled once per run, not
once per process, and a later run (the ``-m "not slow"`` development loop) loads what an earlier
one compiled instead of compiling it again: most of a cold run is XLA compilation. Every program
is kept, however short its compilation (the many small programs of the property tests add up).
A cached program is the one XLA would compile: the key holds the program, the compile options,
the XLA flags and the jax and jaxlib versions. The folder may be deleted at any time. It has no
size cap: JAX's cap (``jax_compilation_cache_max_size``) rescans the whole folder, thousands
of entries, under one lock shared by the workers at every write.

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

import os
from collections import Counter
from pathlib import Path

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache_base = os.environ.get("JAXPOSE_CACHE") or Path.home() / ".cache" / "jaxpose"
    os.environ["JAX_COMPILATION_CACHE_DIR"] = str(Path(_cache_base) / "xla-tests")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")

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


def _group(item) -> str:
    mark = item.get_closest_marker("xdist_group")
    return mark.kwargs.get("name", mark.args[0] if mark.args else "")


def pytest_collection_modifyitems(items):
    """A test with no ``xdist_group`` mark joins its module's group (one work unit per module).
    Groups run longest first: xdist hands out work units in collection order, so a long unit
    handed out last would run alone while the other worker idles. A unit's length is not known
    before it runs; its count of ``slow`` tests stands in for it (stable order otherwise).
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
    slow = Counter(_group(item) for item in items if item.get_closest_marker("slow"))
    items.sort(key=lambda item: -slow[_group(item)])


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
