"""The DEM material's fitted mu(I) law (a TOML file), as the continuum reads it.

Format (shared with the harness, which writes it with ``tomli_w``; e.g.
``dem_inputs/materials/glass-2mm.toml``)::

    [material]   name, d [m], rho_p [kg/m^3]
    [law]        mu_s, mu_2, I0, phi          mu(I) = mu_s + (mu_2 - mu_s)/(I0/I + 1),
                                              P = phi rho_p g z cos(theta)
    [law.ci95]   mu_s, mu_2, I0, phi = [low, high]   ([nan, nan]: unknown, no spread drawn)
    [law.bootstrap]  mu_s, mu_2, I0 (optional, joint samples of equal length; phi optional;
                 non-finite samples or samples outside the law's domain are dropped and counted)
    [phi_of_I]   phi_max, b (optional: phi(I) = phi_max - b I, da Cruz et al. 2005)
    [provenance] free-form

``load_material(path) -> Material`` validates every field (InputError naming it, e.g.
``law.mu_2``); ``Material.layer(theta_deg, h)`` builds the continuum's LayerParams (phi = phi(I*)
when ``[phi_of_I]`` is given: I* depends on theta, mu_s, mu_2, I0 only, so this is not circular);
``Material.samples(n)`` gives laws drawn from the law's uncertainty: the joint bootstrap samples
when present (their correlations kept), else independent normals from the 95 % intervals
(sd = width / 3.92; correlations unknown, stated in the output as ``band_source``);
``band(values)`` turns per-sample predictions into a two-element 95 % interval.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .tools.errors import InputError, check_range

LAW_KEYS = ("mu_s", "mu_2", "I0", "phi")
BAND_SAMPLES = 40          # default number of laws solved for a prediction band
BAND_LEVEL = 0.95


@dataclass(frozen=True)
class Material:
    name: str
    d: float
    rho_p: float
    mu_s: float
    mu_2: float
    I0: float
    phi: float
    ci95: dict
    bootstrap: dict | None = None
    phi_of_I: dict | None = None
    provenance: dict = field(default_factory=dict)
    path: str = ""
    bootstrap_dropped: int = 0       # joint samples outside the law's domain or non-finite

    def phi_at(self, i_star: float) -> float:
        if self.phi_of_I:
            return float(self.phi_of_I["phi_max"] - self.phi_of_I["b"] * i_star)
        return self.phi

    def layer(self, theta_deg: float, h: float, *, d: float | None = None, g: float | None = None,
              law: dict | None = None):
        """LayerParams of this material at inclination theta_deg and thickness h (d: the grain
        diameter, by default the material's; ``law``: override mu_s, mu_2, I0, phi, e.g. a sample)."""
        from .params import G, LayerParams
        lw = {"mu_s": self.mu_s, "mu_2": self.mu_2, "I0": self.I0, "phi": self.phi}
        if law:
            lw.update(law)
        kw = dict(d=self.d if d is None else float(d), theta_deg=float(theta_deg), h=float(h),
                  mu_s=float(lw["mu_s"]), mu_2=float(lw["mu_2"]), i0=float(lw["I0"]),
                  rho_p=self.rho_p, phi=float(lw["phi"]), g=G if g is None else float(g))
        if self.phi_of_I and not (law and "phi" in law):
            lay = LayerParams(**kw)
            kw["phi"] = self.phi_at(lay.i_star)
        return LayerParams(**kw)

    @property
    def band_source(self) -> str:
        return "bootstrap" if self.bootstrap else "ci95"

    def samples(self, n: int = BAND_SAMPLES, seed: int = 0) -> list[dict]:
        """Up to n laws {mu_s, mu_2, I0, phi} from the law's uncertainty (see module docstring)."""
        rng = np.random.default_rng(seed)
        if self.bootstrap:
            m = len(self.bootstrap["mu_s"])
            idx = np.arange(m) if m <= n else np.unique(np.linspace(0, m - 1, n).round().astype(int))
            out = []
            for i in idx:
                s = {k: float(self.bootstrap[k][i]) for k in ("mu_s", "mu_2", "I0")}
                if "phi" in self.bootstrap:
                    s["phi"] = float(self.bootstrap["phi"][i])
                else:
                    s["phi"] = float(_normal(rng, self.phi, self.ci95["phi"]))
                out.append(s)
            return out
        return [{k: float(_normal(rng, getattr(self, k), self.ci95[k])) for k in LAW_KEYS}
                for _ in range(int(n))]

    def summary(self) -> dict:
        return {"material": self.name, "material_file": self.path, "d": self.d, "rho_p": self.rho_p,
                "mu_s": self.mu_s, "mu_2": self.mu_2, "I0": self.I0, "phi": self.phi,
                "band_source": self.band_source, "bootstrap_dropped": self.bootstrap_dropped}


def sample_layers(material: Material, layer, n: int | None = None) -> tuple[list, int]:
    """LayerParams of ``layer``'s theta, h, d, g for laws sampled from ``material`` (module
    docstring); samples without steady flow at this theta (outside atan mu_s < theta < atan mu_2) are
    dropped and counted: returns (layers, dropped)."""
    from .tools.errors import InputError as _IE
    out, dropped = [], 0
    for s in material.samples(BAND_SAMPLES if n is None else int(n)):
        try:
            out.append(material.layer(layer.theta_deg, layer.h, d=layer.d, g=layer.g, law=s))
        except _IE:
            dropped += 1
    return out, dropped


def _normal(rng, centre, ci):
    if ci is None:                  # unknown interval: the point estimate
        return centre
    lo, hi = ci
    sd = (hi - lo) / (2 * 1.959964)
    return centre + sd * rng.standard_normal() if sd > 0 else centre


def band(values, level: float = BAND_LEVEL) -> list | None:
    """Central ``level`` interval [low, high] of per-sample predictions (None if fewer than 2)."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size < 2:
        return None
    q = (1.0 - level) / 2.0
    return [float(np.quantile(v, q)), float(np.quantile(v, 1.0 - q))]


def _table(doc, key, path, required=True):
    t = doc.get(key)
    if t is None:
        if required:
            raise InputError(key, None, f"a [{key}] table", f"missing in {path}")
        return None
    if not isinstance(t, dict):
        raise InputError(key, t, f"a [{key}] table")
    return t


def _num(t, prefix, key, lo=None, hi=None, lo_open=True, unit=""):
    if key not in t:
        raise InputError(f"{prefix}.{key}", None, "a number", "missing")
    v = t[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"{prefix}.{key}", v, "a number")
    return check_range(f"{prefix}.{key}", v, lo, hi, lo_open=lo_open, unit=unit)


def load_material(path) -> Material:
    """Read and validate a material file (InputError naming the field on any problem)."""
    p = Path(path)
    if not p.is_file():
        raise InputError("material", str(path), "an existing TOML material file")
    try:
        doc = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError("material", str(path), "a TOML file", str(exc)) from None
    m = _table(doc, "material", p)
    name = m.get("name", p.stem)
    if not isinstance(name, str):
        raise InputError("material.name", name, "a string")
    d = _num(m, "material", "d", 0.0, 0.1, unit="m")
    rho = _num(m, "material", "rho_p", 0.0, 1e5, unit="kg/m^3")
    lw = _table(doc, "law", p)
    mu_s = _num(lw, "law", "mu_s", 0.0, 10.0, lo_open=False)
    mu_2 = _num(lw, "law", "mu_2", 0.0, 10.0)
    if not mu_2 > mu_s:
        raise InputError("law.mu_2", mu_2, f"mu_2 > mu_s = {mu_s:g}", "the friction law must increase with I")
    i0 = _num(lw, "law", "I0", 0.0, 1e3)
    phi = _num(lw, "law", "phi", 0.0, 1.0, unit="solid fraction")
    ci = lw.get("ci95")
    if not isinstance(ci, dict):
        raise InputError("law.ci95", ci, "a [law.ci95] table with mu_s, mu_2, I0, phi = [low, high]")
    ci95 = {}
    for k in LAW_KEYS:
        v = ci.get(k)
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float))
                                                             and not isinstance(x, bool) for x in v)):
            raise InputError(f"law.ci95.{k}", v, "a two-element list [low, high]")
        lo, hi = float(v[0]), float(v[1])
        if math.isnan(lo) and math.isnan(hi):
            ci95[k] = None                    # unknown (the fit had no bootstrap): no spread drawn
            continue
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise InputError(f"law.ci95.{k}", v, "finite low <= high (or [nan, nan]: unknown)")
        # (a percentile interval need not contain the point estimate: not required)
        ci95[k] = (lo, hi)
    boot = lw.get("bootstrap")
    boot_dropped = 0
    if boot is not None:
        if not isinstance(boot, dict):
            raise InputError("law.bootstrap", boot, "a [law.bootstrap] table of equal-length lists")
        keys = [k for k in ("mu_s", "mu_2", "I0", "phi") if k in boot]
        if any(k not in boot for k in ("mu_s", "mu_2", "I0")):
            missing = [k for k in ("mu_s", "mu_2", "I0") if k not in boot][0]
            raise InputError(f"law.bootstrap.{missing}", None, "a list of samples (with mu_s, mu_2, I0)")
        lens = {len(boot[k]) if isinstance(boot[k], list) else -1 for k in keys}
        if len(lens) != 1 or -1 in lens:
            raise InputError("law.bootstrap", {k: (len(boot[k]) if isinstance(boot[k], list) else boot[k])
                                               for k in keys}, "lists of the same length")
        try:
            arr = {k: np.asarray(boot[k], float) for k in keys}
        except (TypeError, ValueError):
            raise InputError("law.bootstrap", "non-numeric sample", "lists of numbers") from None
        # a bootstrap fit may fail or wander out of the law's domain: such joint samples are
        # dropped (and counted), the others kept with their correlations
        ok = np.ones(len(arr["mu_s"]), bool)
        for k in keys:
            ok &= np.isfinite(arr[k])
        ok &= (arr["mu_2"] > arr["mu_s"]) & (arr["I0"] > 0) & (arr["mu_s"] >= 0)
        if "phi" in arr:
            ok &= (arr["phi"] > 0) & (arr["phi"] <= 1)
        boot_dropped = int((~ok).sum())
        boot = {k: [float(x) for x in arr[k][ok]] for k in keys} if ok.sum() >= 2 else None
    poi = doc.get("phi_of_I")
    if poi is not None:
        if not isinstance(poi, dict):
            raise InputError("phi_of_I", poi, "a [phi_of_I] table with phi_max, b")
        pm_, b_ = poi.get("phi_max", 0.0), poi.get("b", 0.0)
        if (pm_ == 0.0 and b_ == 0.0) or any(isinstance(x, float) and math.isnan(x) for x in (pm_, b_)):
            poi = None                        # the format's empty placeholder, or not fitted
        else:
            pm = _num(poi, "phi_of_I", "phi_max", 0.0, 1.0)
            b = _num(poi, "phi_of_I", "b", -100.0, 100.0)
            poi = {"phi_max": pm, "b": b}
    prov = doc.get("provenance", {})
    return Material(name, d, rho, mu_s, mu_2, i0, phi, ci95, boot, poi,
                    prov if isinstance(prov, dict) else {"note": prov}, str(p), boot_dropped)
