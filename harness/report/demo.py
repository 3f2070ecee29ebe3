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
# the committed campaign the demo's points are set beside: the calibrated drum, 8 mm slab,
# the Fig. 2 design, 8.2 s (dem_inputs/campaigns/drum-dphi/levers/, run 000)
CAMPAIGN = REPO / "dem_inputs" / "campaigns" / "drum-dphi" / "levers" / "summary.json"
CAMPAIGN_RUN = "000-omega1.13097"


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
    if CAMPAIGN.is_file():
        js["beside_campaign"] = beside_campaign(js, out, CAMPAIGN, CAMPAIGN_RUN)
    return {"state": "done", "run_dir": str(run_dir), "report": str(out), "summary": s,
            "json": js}


def beside_campaign(js: dict, out: Path, campaign: Path, run: str) -> dict:
    """The demo's phase lags against tau beside the committed campaign's curve of the same
    drum (camera rows of ``run`` in the drum-campaign summary ``campaign``): a figure
    ``beside_campaign.png`` and a section appended to the report's summary.md. Returns the
    figure path and, per demo point, the campaign's delta_phi interpolated at its tau."""
    import json
    import numpy as np
    from continuum.tools.figures import pyplot
    from continuum.tools.io import atomic_write_text, save_png
    c = json.loads(Path(campaign).read_text(encoding="utf-8"))
    rows = sorted((r for r in c.get("rows", []) if r.get("run") == run
                   and r.get("source") == "camera"), key=lambda r: r["tau"])
    if not rows:
        return {"figure": None, "points": []}
    ct = np.array([r["tau"] for r in rows])
    cy = np.array([r["phase_lag_rad"] for r in rows])
    pts = []
    for p in js["phase_lags"]:
        tau = p.get("tau_tan")
        inside = tau is not None and ct[0] <= tau <= ct[-1]
        pts.append({"f": p["f"], "tau": tau, "phase_lag_rad": p["phase_lag_rad"],
                    "ci_noise_low": p.get("ci_noise_low"), "ci_noise_high": p.get("ci_noise_high"),
                    "campaign_phase_lag_rad": float(np.interp(tau, ct, cy)) if inside else None})
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    ax.errorbar(ct, cy, yerr=[[r["phase_lag_rad"] - r["ci_low"] for r in rows],
                              [r["ci_high"] - r["phase_lag_rad"] for r in rows]],
                fmt="o-", color="0.4", capsize=2, label=f"committed campaign ({run}, 8.2 s, camera)")
    ok = [p for p in pts if p["tau"] is not None]
    ax.errorbar([p["tau"] for p in ok], [p["phase_lag_rad"] for p in ok],
                yerr=[[p["phase_lag_rad"] - (p["ci_noise_low"] if p["ci_noise_low"] is not None
                                              else p["phase_lag_rad"]) for p in ok],
                      [(p["ci_noise_high"] if p["ci_noise_high"] is not None else p["phase_lag_rad"])
                       - p["phase_lag_rad"] for p in ok]],
                fmt="D", color="tab:red", ms=7, capsize=3, label="this machine's demo (2.1 s, noise floor)")
    ax.set_xlabel("τ = t_η f (u_top measured, μ = tan θ: no φ)")
    ax.set_ylabel("δφ [rad] (95 %)")
    ax.set_title("the demo beside the committed drum campaign (calibrated grains, 8 mm slab)",
                 fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    png = save_png(fig, Path(out) / "beside_campaign.png")
    md = Path(out) / "summary.md"
    lines = ["", "## Beside the committed campaign", "",
             f"The same calibrated drum in `{Path(campaign).parent.name}` ({run}), camera rows; "
             "the campaign's δφ interpolated at this run's τ:", "",
             "| f [Hz] | τ | δφ here [noise-floor 95 %] | campaign at this τ |", "|---:|---:|---|---:|"]
    for p in pts:
        camp = "outside its τ range" if p["campaign_phase_lag_rad"] is None else f"{p['campaign_phase_lag_rad']:.3f}"
        lo = "-" if p["ci_noise_low"] is None else f"{p['ci_noise_low']:.3f}"
        hi = "-" if p["ci_noise_high"] is None else f"{p['ci_noise_high']:.3f}"
        tau = "-" if p["tau"] is None else f"{p['tau']:.3f}"
        lines.append(f"| {p['f']:.3f} | {tau} | {p['phase_lag_rad']:.3f} [{lo}, {hi}] | {camp} |")
    lines += ["", "![beside_campaign](beside_campaign.png)", ""]
    if md.is_file():
        atomic_write_text(md, md.read_text(encoding="utf-8") + "\n".join(lines))
    return {"figure": str(png), "points": pts}
