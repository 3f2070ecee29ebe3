"""The hostile-input campaign (tests/cli/bad_inputs.py) as tests: every bad input to every
command is refused with one clear line (exit 2, or 3 for a failed computation), before any
engine starts; plus property-based cases (hypothesis) over option values, spec fields and
run names. In-process (``harness.cli.main``): no engine, no subprocess per case.
"""
from __future__ import annotations

import json
import math
import signal
from contextlib import contextmanager
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bad_inputs as B
from continuum.tools.errors import InputError
from harness.cli import main


class _Hang(BaseException):
    """Not an Exception: the CLI's error path must not swallow it."""


@contextmanager
def _deadline(seconds: int):
    def boom(*_):
        raise _Hang(f"no answer within {seconds} s")
    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _cli(argv, capsys, seconds=60):
    with _deadline(seconds):
        try:
            rc = main(list(argv))
        except SystemExit as exc:              # argparse: usage error
            rc = exc.code
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    return B.make_fixtures(tmp_path_factory.mktemp("fx"))


def test_campaign_is_broad():
    assert len(B.CASES) >= 100
    assert len({c.id for c in B.CASES}) == len(B.CASES)
    commands = {c.argv[0] if c.argv[0] not in ("continuum", "bench") else
                " ".join(c.argv[:2]) for c in B.CASES}
    assert len(commands) >= 18, sorted(commands)      # every command drumrheo has


@pytest.mark.parametrize("case", B.CASES, ids=[c.id for c in B.CASES])
def test_bad_input_gets_one_clear_line(case, fixtures, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    # a case that wrongly got as far as the engine must not simulate for minutes
    monkeypatch.setenv("DRUMRHEO_LIGGGHTS", "/bin/false")
    rc, out, err = _cli(B.expand(case, fixtures, tmp_path / "runs"), capsys)
    outcome, why = B.classify(case, rc, out, err)
    assert outcome == "clear", f"{outcome}: {why}\n{err[-1500:]}"
    assert rc == case.code, err
    # nothing started: no run folder reached the engine
    assert not any('"running"' in p.read_text() for p in tmp_path.rglob("status.json"))


# ---- property-based ------------------------------------------------------------------------
def _strict_json(text: str) -> list:
    def bad(c):
        raise ValueError(f"bare {c} in JSON")
    return [json.loads(ln, parse_constant=bad) for ln in text.strip().splitlines()]


def _one_error_naming(err: str, name: str) -> bool:
    lines = [ln for ln in err.strip().splitlines() if "error:" in ln]
    return len(lines) == 1 and name in lines[0] and "Traceback" not in err


FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                   st.sampled_from([0.0, -0.0, 1e-320, 1e300, -1.0, 0.1, 2.0, 1e6, 1e7]))


@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(tau=FLOATS)
def test_linear_tau_any_float(tau, capsys):
    rc, out, err = _cli(["continuum", "linear", "--json", "--tau", repr(tau)], capsys)
    if rc == 0:
        row = _strict_json(out)[0]
        assert math.isfinite(row["phase_lag_rad"] if "phase_lag_rad" in row else
                             next(v for k, v in row.items() if "phi" in k or "lag" in k))
    else:
        assert rc == 2 and _one_error_naming(err, "--tau"), err


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ci=FLOATS)
def test_phase_ci_any_float(ci, fixtures, capsys):
    rc, out, err = _cli(["phase", str(fixtures / "good.h5"), "--json", "--n-boot", "10",
                         "--ci", repr(ci)], capsys)
    if rc == 0:
        assert 0 < ci < 1
        for row in _strict_json(out):
            assert row["ci_low"] is None or row["ci_low"] <= row["ci_high"]
    else:
        assert rc == 2 and _one_error_naming(err, "--ci"), err


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(min_value=-10**12, max_value=10**12))
def test_phase_n_boot_any_int_is_checked_before_work(n, fixtures, capsys):
    if 10 <= n <= 10**6:
        n += 10**6                               # valid ones cost a bootstrap: shift them out
    rc, out, err = _cli(["phase", str(fixtures / "good.h5"), "--n-boot", str(n)], capsys,
                        seconds=20)
    assert rc == 2 and _one_error_naming(err, "--n-boot"), err


SPEC_FIELDS = ["grains.density", "grains.friction", "grains.restitution", "grains.poisson",
               "grains.youngs_modulus", "scene.radius", "scene.fill", "scene.omega",
               "scene.length", "numerics.dt", "numerics.seed", "numerics.skin",
               "schedule.record", "schedule.fill_max_chunks", "output.dump_rate",
               "forcing.components[0].frequency",
               "forcing.components[0].peak_acceleration"]
VALUES = st.one_of(FLOATS, st.integers(min_value=-2**70, max_value=2**70),
                   st.text(max_size=8), st.booleans(), st.lists(st.floats(), max_size=2),
                   st.none())


@settings(max_examples=300, deadline=None, derandomize=True)
@given(field=st.sampled_from(SPEC_FIELDS), value=VALUES)
def test_any_spec_value_is_accepted_or_named(field, value):
    """A spec field set to anything: a valid Spec, or an InputError naming the field; never
    another exception, and a seed that passes is a C int the engine keeps."""
    import tomllib
    from harness.dem.spec import Spec
    from harness.dem.sweep import set_dotted
    d = tomllib.loads((B.REPO / B.TINY).read_text())
    if value is None:
        value = float("nan")
    set_dotted(d, field, value)
    with _deadline(10):
        try:
            s = Spec.from_dict(d)
        except InputError as exc:
            assert exc.field.split(".")[-1].split("[")[0] in field or "forcing" in exc.field \
                or "grains" in exc.field or "scene" in exc.field or "numerics" in exc.field, \
                (field, str(exc))
            return
    assert 10000 < s.numerics.seed <= 2**31 - 1
    assert all(math.isfinite(float(x)) for x in (s.dt, s.scene.radius, s.grains.density))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(name=st.text(max_size=40))
def test_any_run_name_stays_inside_the_runs_folder(name, tmp_path_factory):
    from harness.dem.store import check_name
    runs = Path("/nonexistent-runs-root")
    try:
        check_name("--name", name)
    except InputError as exc:
        assert "--name" in str(exc)
        return
    p = (runs / name).resolve()
    assert p.parent == runs and p.name == name
    assert all(ord(c) >= 32 and ord(c) != 127 for c in name)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seed=st.integers(min_value=0, max_value=2**64))
def test_seed_primality_is_fast_and_exact(seed):
    from harness.dem.spec import is_prime
    with _deadline(2):
        p = is_prime(seed)
    if seed < 10**6:
        assert p == (seed > 1 and all(seed % k for k in range(2, int(seed**0.5) + 1)))
    elif p:                                       # Fermat witness for the claimed primes
        assert all(pow(a, seed - 1, seed) == 1 for a in (2, 3, 5, 7, 11, 13))


def test_every_default_is_inside_its_range():
    """The range table never refuses a command's own defaults (main's 'auto' defaults)."""
    import argparse
    from harness.cli import build_parser
    from harness.cli.ranges import RULES, Num

    def walk(parser, prefix, seen):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                for name, sp in a.choices.items():
                    walk(sp, f"{prefix} {name}".strip(), seen)
        for a in parser._actions:
            r = RULES.get(prefix, {}).get(a.dest)
            if isinstance(r, Num) and a.default is not None:
                for v in (a.default if isinstance(a.default, list) else [a.default]):
                    r.check("--" + a.dest, v)
                    seen.append((prefix, a.dest))
    seen: list = []
    walk(build_parser(), "", seen)
    assert len(seen) >= 40
