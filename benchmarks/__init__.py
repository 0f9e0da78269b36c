"""Benchmark harness: ``python -m benchmarks SUITE [--quick] [--json FILE]``.

A suite is a module ``benchmarks/<suite>.py`` (or package) that defines ``DESCRIPTION`` and
``run(quick: bool) -> dict``. The harness writes the returned dict as one JSON object (atomically:
temp file, then rename). Speed is measured side by side with the named peer in the same run and
reported as ratios; see ``benchmarks/_timing.py``.
"""
