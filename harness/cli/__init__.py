"""The ``drumrheo`` command line.

Each layer owns its subcommands: a module listed in ``COMMAND_MODULES`` exposes
``register(subparsers, bench_subparsers)`` and sets ``func`` on the parsers it adds.
``func(args)`` returns an exit code (or None for 0). Every command that prints figures
takes ``--json`` (one JSON object per line on stdout).
"""
from __future__ import annotations

import argparse
import importlib
import sys

from continuum.errors import InputError
from continuum.cli_args import emit as emit_json   # noqa: F401  (one JSON printer; re-exported)

# Order = order in --help. Modules are imported lazily-but-eagerly here; keep their
# top-level imports light (import numba / LIGGGHTS helpers inside func).
COMMAND_MODULES = [
    "continuum.cli",        # drumrheo continuum ...; drumrheo bench continuum
    "harness.cli.dem",      # drumrheo deck / run / sweep; drumrheo bench dem
    "harness.cli.tracks",   # drumrheo tracks / phase
    "harness.cli.analysis", # drumrheo compare / demo
    "harness.cli.rheology", # drumrheo profiles / rheology
    "harness.cli.video",    # drumrheo track; drumrheo bench tracker
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drumrheo",
        description="Rheology of flowing granular matter: DEM, video tracking, mu(I) continuum.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    bench = sub.add_parser("bench", help="measured speed against error; reports under runs/bench/")
    bench_sub = bench.add_subparsers(dest="target", metavar="TARGET")
    bench_sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub, bench_sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc = args.func(args)
    except InputError as exc:
        print(f"drumrheo: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("drumrheo: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
