"""The ``drumrheo`` command line.

Each layer owns its subcommands: a module listed in ``COMMAND_MODULES`` exposes
``register(subparsers, bench_subparsers)`` and sets ``func`` on the parsers it adds.
``func(args)`` returns an exit code (or None for 0). Every command that prints figures
takes ``--json`` (one JSON object per line on stdout).
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path

from continuum.tools.errors import InputError
from continuum.cli_args import emit as emit_json   # noqa: F401  (one JSON printer; re-exported)

# Order = order in --help. Modules are imported lazily-but-eagerly here; keep their
# top-level imports light (import numba / LIGGGHTS helpers inside func).
COMMAND_MODULES = [
    "continuum.cli",        # drumrheo continuum ...; drumrheo bench continuum
    "harness.cli.dem",      # drumrheo deck / run / sweep; drumrheo bench dem
    "harness.cli.tracks",   # drumrheo tracks / phase
    "harness.cli.analysis", # drumrheo compare / demo
    "harness.cli.rheology", # drumrheo profiles / rheology
    "harness.cli.calibrate",# drumrheo calibrate
    "harness.cli.campaign", # drumrheo drum-campaign
    "harness.cli.video",    # drumrheo track; drumrheo bench tracker
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drumrheo",
        description="Rheology of flowing granular matter: DEM, video tracking, mu(I) continuum.",
        epilog="Exit codes: 0 done, 2 bad input, 3 failed computation. --debug (anywhere) "
               "shows a traceback instead of the one-line error.")
    parser.add_argument("--debug", action="store_true",
                        help="show the Python traceback of an error (anywhere on the line)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    bench = sub.add_parser("bench", help="measured speed against error; reports under runs/bench/")
    bench_sub = bench.add_subparsers(dest="target", metavar="TARGET")
    bench_sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub, bench_sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command. Exit codes: 0 done, 2 bad input (a field, file or option, named on
    one line of stderr), 3 a computation that failed (an engine run, a full disk), 130
    interrupted. ``--debug`` (anywhere on the line) shows the traceback instead."""
    console = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    args = parser.parse_args(argv)
    if not debug:
        sys.unraisablehook = _quiet_hdf5_dealloc
    out_new = _new_out_folder(args)
    try:
        from harness.cli.ranges import check_args
        check_args(args)                 # every option's range, before any work starts
        _continuum_input(args)
        rc = args.func(args)
    except KeyboardInterrupt:
        print("drumrheo: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:          # noqa: BLE001 - the one error path of the CLI
        if debug:
            raise
        code, msg = describe_error(exc)
        _remove_partial_out(out_new)
        print(f"drumrheo: error: {msg}", file=sys.stderr)
        if console and code == 3:
            # a failed write can leave HDF5 objects that crash the interpreter's exit;
            # everything (status.json, the message) is written by now
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        return code
    return int(rc or 0)


def _continuum_input(args) -> None:
    """``continuum response|periodic --spec SPEC`` (or ``--run RUN`` whose flow_state.json
    predates the forcing in it): the spec read by the one spec parser (harness.dem.spec) and
    handed to the continuum in the schema of the file the harness writes for it
    (``Spec.continuum_input``; continuum.dem_input), as ``args.continuum_input``."""
    if getattr(args, "command", None) != "continuum" or \
            getattr(args, "continuum_command", None) not in ("response", "periodic"):
        return
    from harness.dem.spec import load_spec
    spec = getattr(args, "spec", None)
    run = getattr(args, "run", None)
    if spec is not None:
        args.continuum_input = load_spec(spec).continuum_input()
    elif run is not None and Path(run).is_dir():
        from harness.run import Run
        r = Run(run)
        flow = r.flow                      # None when absent or unreadable: the continuum says
        if not (isinstance(flow, dict) and flow.get("forcing")) and r.status:
            if r.state != "done":
                raise InputError("RUN_DIR", str(run), "a finished run (status.json state done)",
                                 f"state is {r.state!r}")
            args.continuum_input = r.typed_spec.continuum_input()


def _new_out_folder(args):
    """The command's ``--out`` folder if it does not exist yet (a refused or failed command
    removes what it made there: nothing half-written may look like a result)."""
    out = getattr(args, "out", None)
    if out is None:
        return None
    p = Path(out)
    return None if p.exists() or p.suffix else p     # files are written atomically


def _remove_partial_out(p) -> None:
    import shutil
    if p is not None and p.is_dir():
        shutil.rmtree(p, ignore_errors=True)


def _quiet_hdf5_dealloc(u) -> None:
    """After a failed write (full disk) h5py's object destructors fail again and again;
    the error itself is reported once, by the command. Anything else is printed."""
    if "h5py" in repr(getattr(u, "object", "")) or "h5py" in str(getattr(u, "err_msg", "")):
        return
    sys.__unraisablehook__(u)


# errno values that mean "this path is wrong" (bad input) rather than "the machine failed"
_BAD_PATH_ERRNOS = {2, 13, 17, 20, 21, 30, 36, 40}   # ENOENT EACCES EEXIST ENOTDIR EISDIR
                                                      # EROFS ENAMETOOLONG ELOOP


def describe_error(exc: BaseException) -> tuple[int, str]:
    """(exit code, one line) for an exception that reached the CLI."""
    from continuum.tools.errors import ComputationFailed, one_line
    if isinstance(exc, InputError):
        return 2, one_line(str(exc))
    if isinstance(exc, ComputationFailed):
        return 3, one_line(str(exc))
    if isinstance(exc, UnicodeDecodeError):
        return 2, one_line(f"input is not UTF-8 text (byte {exc.start}: {exc.reason})")
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else "a file"
        what = exc.strerror or str(exc)
        if exc.errno in _BAD_PATH_ERRNOS or isinstance(exc, (
                FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError,
                FileExistsError)):
            return 2, one_line(f"{where}: {what}; valid: a path that can be read or "
                               "written as the command needs")
        return 3, one_line(f"{where}: {what} (errno {exc.errno})")
    mod = type(exc).__module__ or ""
    if mod.startswith("h5py") or "HDF5" in str(exc) or "h5py" in str(exc):
        return 2, one_line(f"not a readable HDF5 file of the expected layout: {exc}")
    return 3, one_line(f"{type(exc).__name__}: {exc} (unexpected; --debug shows where)")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
