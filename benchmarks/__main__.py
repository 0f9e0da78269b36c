"""Command line of the benchmark harness (see ``benchmarks/__init__.py``)."""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from pathlib import Path

import benchmarks
from jaxpose._atomic import write_json_atomic


def available_suites() -> list[str]:
    """Names of the suites (public modules or packages directly under ``benchmarks/``)."""
    return sorted(
        m.name for m in pkgutil.iter_modules(benchmarks.__path__) if not m.name.startswith("_")
    )


def main(argv: list[str] | None = None) -> int:
    suites = available_suites()
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__)
    parser.add_argument("suite", nargs="?", help=f"one of: {', '.join(suites) or '(none yet)'}")
    parser.add_argument("--quick", action="store_true", help="small sizes, a few minutes on 2 CPUs")
    parser.add_argument("--json", type=Path, metavar="FILE", help="write the results here")
    parser.add_argument("--list", action="store_true", help="list the suites and exit")
    args = parser.parse_args(argv)
    if args.list or args.suite is None:
        for name in suites:
            mod = importlib.import_module(f"benchmarks.{name}")
            print(f"{name:12s} {getattr(mod, 'DESCRIPTION', '')}")
        return 0
    if args.suite not in suites:
        print(
            f"benchmarks: error: unknown suite {args.suite!r}; choose from {suites}",
            file=sys.stderr,
        )
        return 2
    module = importlib.import_module(f"benchmarks.{args.suite}")
    result = module.run(quick=args.quick)
    result = {"suite": args.suite, "quick": bool(args.quick), **result}
    text = json.dumps(result, indent=2, sort_keys=True)
    if args.json:
        write_json_atomic(args.json, result, sort_keys=True)
        print(f"wrote {args.json}")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
