"""``drumrheo demo`` (the main job of ``make demo``): the embedded default case end to end.

demo spec (dem_inputs/examples/demo-*.toml) -> deck -> LIGGGHTS (harness.dem.runner, resumable)
-> virtual camera tracks -> phase lags -> continuum prediction -> report folder with figures.
Progress goes to stderr at every stage; the last line printed says where the report is.
"""
from __future__ import annotations

import glob
import sys
import time
from pathlib import Path

from continuum.tools.errors import InputError

REPO = Path(__file__).resolve().parents[2]


def find_demo_spec(spec=None) -> Path:
    if spec:
        p = Path(spec)
        if not p.is_file():
            raise InputError("--spec", str(spec), "an existing spec TOML file")
        return p
    hits = sorted(glob.glob(str(REPO / "dem_inputs" / "examples" / "demo-*.toml")))
    if not hits:
        raise InputError("demo spec", "dem_inputs/examples/demo-*.toml", "one demo spec file",
                         "not found")
    return Path(hits[0])


def _stage(i, n, msg):
    print(f"[demo {i}/{n}] {msg}", file=sys.stderr, flush=True)


def run_demo(spec=None, runs_dir="runs", nprocs: int = 2) -> dict:
    """Run the demo spec (resumable), then tracks, phase lags and the continuum report.
    Returns {state, run_dir, report, summary, json, error}; prints progress to stderr."""
    from harness.report.compare import run_compare
    from harness.dem.runner import run_spec
    from harness.dem.spec import load_spec
    t0 = time.monotonic()
    spec_path = find_demo_spec(spec)
    sp = load_spec(spec_path)                         # validated before the engine starts
    runs_dir = Path(runs_dir)
    _stage(1, 3, f"LIGGGHTS run of {spec_path.name} into {runs_dir}/ (resumes if interrupted)")
    st = run_spec(sp, runs_dir, nprocs=int(nprocs), progress=True)
    run_dir = runs_dir / st.get("name", "")
    if st.get("state") != "done":
        return {"state": st.get("state"), "run_dir": str(run_dir), "error": st.get("error")}
    _stage(2, 3, f"camera tracks, phase lags and continuum comparison of {run_dir}")
    out = runs_dir / f"report-{run_dir.name}"
    s = run_compare([run_dir], out, None, n_boot=300, progress=True)
    _stage(3, 3, f"report written ({time.monotonic() - t0:.0f} s wall)")
    r = s["runs"][0]
    js = {"report": str(out), "summary_md": str(out / "summary.md"),
          "figures": s["figures"], "run_dir": str(run_dir),
          "phase_lags": [{k: x.get(k) for k in (
              "f", "phase_lag_rad", "ci_low", "ci_high", "ci_noise_low", "ci_noise_high",
              "snr", "noise_floor_m_s", "tau_tan", "dphi_continuum", "amplitude_ratio",
              "se_ratio_noise", "amplitude_ratio_continuum")} for x in r["rows"]],
          "record_s": r.get("record_s"), "n_frames": r.get("n_frames"),
          "n_tracks": r.get("n_tracks"), "phi_continuum": r.get("phi_continuum"),
          "mu_fit": r["mu_fit"]["mu"], "tan_theta": r["tan_theta"],
          "wall_time_s": time.monotonic() - t0}
    return {"state": "done", "run_dir": str(run_dir), "report": str(out), "summary": s,
            "json": js}
