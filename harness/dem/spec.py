"""Typed, frozen DEM specs: grains, scene, forcing, numerics, schedule, output.

A ``Spec`` is read from TOML (``Spec.from_toml``), written back (``spec.to_toml()``, which
round-trips exactly) and has a stable ``digest()`` (sha256 of the canonical TOML). Every field
is validated on construction: bad input raises ``continuum.tools.errors.InputError(field, value,
valid)`` with a dotted field name, before any engine starts. SI units throughout
(m, s, kg, Pa, rad); ``omega`` is in rad/s (0.18 Hz = 1.131 rad/s).

Optional fields left out of the TOML (``None``) are resolved by documented rules
(``Spec.slab_length``, ``Spec.dt``, ``Spec.skin``) so that a sweep over, e.g., the Young's
modulus keeps a consistent time step. See harness/dem/DEM.md.
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

from continuum.tools.errors import InputError, check_range

from continuum.params import G  # noqa: E402  (the one g)
E_MIN_LIGGGHTS = 5e6            # Pa: LIGGGHTS refuses a smaller Young's modulus in SI units
MAX_COMPONENTS = 8              # forcing sinusoids the deck templates carry (unused ones A = 0)
SLAB_RULE_DIAMETERS = 10.0      # default drum slab length / layer box lengths, in d_max
MIN_SLAB_DIAMETERS = 2.0        # shorter periodic slabs are refused
SKIN_RULE = 0.2                 # default neighbour skin, in d_max (bench dem --profile: 0.5 d cost 1.04-1.12x)
DT_SAFETY = 0.15                # default dt = DT_SAFETY * Rayleigh time (capped by Hertz)
ROLLING_MODELS = ("off", "cdt", "epsd2")
DRUM_STARTS = ("mixed", "layered")
CONTACT_MODELS = ("hertz",)
TANGENTIAL_MODELS = ("history",)


SEED_MAX = 2**31 - 1             # LIGGGHTS reads seeds as C ints


def is_prime(n: int) -> bool:
    """Deterministic Miller-Rabin (exact for n < 3.3e24; the bases cover every int64): a
    trial division up to sqrt(n) hung for a seed near 2**61."""
    if n < 2:
        return False
    small = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37)
    for q in small:
        if n % q == 0:
            return n == q
    d, s = n - 1, 0
    while d % 2 == 0:
        d, s = d // 2, s + 1
    for a in small:
        x = pow(a, d, n)
        if x in (1, n - 1):
            continue
        for _ in range(s - 1):
            x = x * x % n
            if x == n - 1:
                break
        else:
            return False
    return True


def _pos(fieldname: str, v, unit: str = "") -> float:
    return check_range(fieldname, v, 0.0, None, lo_open=True, unit=unit)


def _nonneg(fieldname: str, v, unit: str = "") -> float:
    return check_range(fieldname, v, 0.0, None, lo_open=False, unit=unit)


# ----------------------------------------------------------------------------- grains
@dataclass(frozen=True)
class Grains:
    """One diameter, or a binary mixture by volume fractions (types 1 and 2 in the deck)."""
    diameters: tuple[float, ...] = (0.002,)
    volume_fractions: tuple[float, ...] = (1.0,)
    density: float = 2500.0
    youngs_modulus: float = 5e6          # used in the run (softened)
    youngs_modulus_real: float = 6.3e10  # the material's (glass)
    poisson: float = 0.25
    restitution: float = 0.9             # grain-grain
    restitution_wall: float = 0.9        # grain-wall (drum mesh, or the layer's frozen base)
    friction: float = 0.5                # sliding, grain-grain
    friction_wall: float = 0.5
    rolling_friction: float = 0.01       # used when numerics.rolling_model != "off"
    rolling_friction_wall: float = 0.01

    def validate(self, p: str = "grains") -> None:
        if not isinstance(self.diameters, tuple) or not 1 <= len(self.diameters) <= 2:
            raise InputError(f"{p}.diameters", list(self.diameters) if isinstance(
                self.diameters, tuple) else self.diameters, "a list of 1 or 2 diameters [m]")
        for i, d in enumerate(self.diameters):
            check_range(f"{p}.diameters[{i}]", d, 0.0, 0.05, unit="m")
        if len(self.diameters) == 2 and self.diameters[0] == self.diameters[1]:
            raise InputError(f"{p}.diameters", list(self.diameters),
                             "two different diameters (or a single one)")
        if len(self.volume_fractions) != len(self.diameters):
            raise InputError(f"{p}.volume_fractions", list(self.volume_fractions),
                             f"{len(self.diameters)} fraction(s), one per diameter")
        for i, x in enumerate(self.volume_fractions):
            check_range(f"{p}.volume_fractions[{i}]", x, 0.0, 1.0)
        s = sum(self.volume_fractions)
        if abs(s - 1.0) > 1e-9:
            raise InputError(f"{p}.volume_fractions", list(self.volume_fractions),
                             "fractions summing to 1", why=f"sum = {s:g}")
        check_range(f"{p}.density", self.density, 100.0, 20000.0, unit="kg/m^3")
        check_range(f"{p}.youngs_modulus", self.youngs_modulus, E_MIN_LIGGGHTS, 1e12,
                    lo_open=False, unit="Pa")
        check_range(f"{p}.youngs_modulus_real", self.youngs_modulus_real,
                    self.youngs_modulus, 1e12, lo_open=False, unit="Pa")
        check_range(f"{p}.poisson", self.poisson, 0.0, 0.5, hi_open=True)
        check_range(f"{p}.restitution", self.restitution, 0.0, 1.0)
        check_range(f"{p}.restitution_wall", self.restitution_wall, 0.0, 1.0)
        for n in ("friction", "friction_wall", "rolling_friction", "rolling_friction_wall"):
            check_range(f"{p}.{n}", getattr(self, n), 0.0, 10.0, lo_open=False)

    # derived
    @property
    def softening(self) -> float:
        """youngs_modulus_real / youngs_modulus (>= 1)."""
        return self.youngs_modulus_real / self.youngs_modulus

    @property
    def d_max(self) -> float:
        return max(self.diameters)

    @property
    def d_min(self) -> float:
        return min(self.diameters)

    @property
    def d_mean(self) -> float:
        """Volume-weighted mean diameter."""
        return sum(d * x for d, x in zip(self.diameters, self.volume_fractions))

    def species(self) -> list[tuple[float, float]]:  # noqa: D401 (kept for callers)
        """Always two (diameter, volume fraction) species for the deck (types 1 and 2);
        a single diameter is split 50/50 into two identical templates of type 1."""
        if len(self.diameters) == 1:
            return [(self.diameters[0], 0.5), (self.diameters[0], 0.5)]
        return list(zip(self.diameters, self.volume_fractions))


# ----------------------------------------------------------------------------- scenes
@dataclass(frozen=True)
class DrumSlab:
    """A periodic slab of the rotating drum: axis x, centre y = z = 0, gravity -z."""
    # a drum must oscillate: the phase lag is its measurement (see scene_requires_forcing)
    requires_forcing: ClassVar[bool] = True
    kind: str = "drum"
    radius: float = 0.05
    length: float | None = None        # None: SLAB_RULE_DIAMETERS * d_max
    fill: float = 0.5                  # fraction of the cross-section filled by the bed
    omega: float = 1.131               # rad/s about +x (0.18 Hz)
    packing_fraction: float = 0.60     # of the settled bed, to count the grains
    facets: int = 120                  # STL facets around the circumference
    # closed drum: two end discs in the mesh, rotating and oscillating with the cylinder; the
    # box is then not periodic along x. None (= false) keeps the periodic slab and its digest.
    end_caps: bool | None = None
    # how a two-size bed starts: None (= "mixed": both sizes poured together) or "layered"
    # (the large grains poured first, the small ones on top: a stand-in for the radially
    # segregated state, small grains near the axis, so a run need not turn 50 times first)
    start: str | None = None

    def validate(self, grains: Grains, p: str = "scene") -> None:
        d = grains.d_max
        check_range(f"{p}.radius", self.radius, 5 * d, 1.0, lo_open=False, unit="m")
        if self.length is not None:
            check_range(f"{p}.length", self.length, MIN_SLAB_DIAMETERS * d, 1.0,
                        lo_open=False, unit="m")
        check_range(f"{p}.fill", self.fill, 0.0, 1.0, hi_open=True)
        wmax = math.sqrt(G / self.radius)
        check_range(f"{p}.omega", self.omega, 0.0, wmax, lo_open=True, hi_open=True,
                    unit="rad/s")
        check_range(f"{p}.packing_fraction", self.packing_fraction, 0.3, 0.74)
        if not isinstance(self.facets, int) or not 24 <= self.facets <= 2000:
            raise InputError(f"{p}.facets", self.facets, "an integer 24 <= facets <= 2000")
        if self.end_caps is not None and not isinstance(self.end_caps, bool):
            raise InputError(f"{p}.end_caps", self.end_caps, "true | false")
        if self.start is not None:
            if self.start not in DRUM_STARTS:
                raise InputError(f"{p}.start", self.start, " | ".join(DRUM_STARTS))
            if self.start == "layered" and len(grains.diameters) != 2:
                raise InputError(f"{p}.start", self.start, '"mixed" for one grain size',
                                 why='"layered" needs two diameters')


@dataclass(frozen=True)
class InclinedLayer:
    """Periodic in x (oscillation) and y (downhill); frozen rough base at z = 0."""
    # a layer may be steady: without forcing it is the flow the material's mu(I) is measured on
    requires_forcing: ClassVar[bool] = False
    kind: str = "layer"
    theta: float = 0.4189              # rad (24 deg)
    depth: float = 0.01                # h, m
    lx: float | None = None            # None: SLAB_RULE_DIAMETERS * d_max
    ly: float | None = None
    packing_fraction: float = 0.60
    base_spacing: float = 1.1          # lattice spacing of the frozen base, in d_max
    base_jitter: float = 0.5           # vertical jitter of base grains, in d_max
    # lateral (x, y) jitter of the base grains, in lattice spacings (uniform in +-j/2); None
    # = 0, the plain hexagonal lattice. Below ~24 deg monodisperse grains order on the plain
    # lattice (density peaks every ~1.75 mm) and then slide fast, hiding h_stop.
    base_lateral_jitter: float | None = None

    def validate(self, grains: Grains, p: str = "scene") -> None:
        d = grains.d_max
        check_range(f"{p}.theta", self.theta, 0.0, math.radians(45.0), unit="rad")
        check_range(f"{p}.depth", self.depth, 2 * d, 1.0, lo_open=False, unit="m")
        for n in ("lx", "ly"):
            v = getattr(self, n)
            if v is not None:
                check_range(f"{p}.{n}", v, MIN_SLAB_DIAMETERS * d * 2, 1.0, lo_open=False,
                            unit="m")
        check_range(f"{p}.packing_fraction", self.packing_fraction, 0.3, 0.74)
        check_range(f"{p}.base_spacing", self.base_spacing, 1.0, 1.5, lo_open=False)
        check_range(f"{p}.base_jitter", self.base_jitter, 0.0, 1.0, lo_open=False)
        if self.base_lateral_jitter is not None:
            # above ~1/2 cell, holes open in the base (measured: at 1.0 a grain fell through
            # it and was lost at 22 deg)
            check_range(f"{p}.base_lateral_jitter", self.base_lateral_jitter, 0.0, 0.5,
                        lo_open=False)


SCENES = {"drum": DrumSlab, "layer": InclinedLayer}


def scene_requires_forcing(kind) -> bool:
    """Whether a scene of this kind needs at least one forcing component: the one rule for
    specs (Spec.from_toml) and for runs (harness.tracks.from_dem). A kind that is not known
    needs it (its own error, naming the kind, comes from the spec's validation)."""
    scene = SCENES.get(kind) if isinstance(kind, str) else None
    return True if scene is None else scene.requires_forcing


# ----------------------------------------------------------------------------- forcing
@dataclass(frozen=True)
class Sinusoid:
    """x_k(t) = A cos(2 pi f (t - t0) + phase); give amplitude OR peak_acceleration."""
    frequency: float
    amplitude: float | None = None           # m
    peak_acceleration: float | None = None   # m/s^2, A = a / (2 pi f)^2
    phase: float = 0.0                       # rad, our convention (cos)

    def validate(self, p: str) -> None:
        check_range(f"{p}.frequency", self.frequency, 1e-3, 1000.0, lo_open=False, unit="Hz")
        if (self.amplitude is None) == (self.peak_acceleration is None):
            raise InputError(f"{p}.amplitude", self.amplitude,
                             "exactly one of amplitude [m] or peak_acceleration [m/s^2]")
        if self.amplitude is not None:
            check_range(f"{p}.amplitude", self.amplitude, 0.0, 0.05, unit="m")
        else:
            check_range(f"{p}.peak_acceleration", self.peak_acceleration, 0.0, G,
                        hi_open=True, unit="m/s^2")
            if self.A > 0.05 or not self.A > 0:
                amax = 0.05 * (2 * math.pi * self.frequency) ** 2
                raise InputError(f"{p}.peak_acceleration", self.peak_acceleration,
                                 f"0 < a <= {amax:.4g} m/s^2 at {self.frequency:g} Hz "
                                 "(amplitude a/(2 pi f)^2 <= 0.05 m)")
        check_range(f"{p}.phase", self.phase, -100.0, 100.0, lo_open=False, unit="rad")

    @property
    def A(self) -> float:
        if self.amplitude is not None:
            return float(self.amplitude)
        return float(self.peak_acceleration) / (2 * math.pi * self.frequency) ** 2

    @property
    def accel(self) -> float:
        return self.A * (2 * math.pi * self.frequency) ** 2


@dataclass(frozen=True)
class Forcing:
    components: tuple[Sinusoid, ...] = ()

    def validate(self, p: str = "forcing") -> None:
        if len(self.components) > MAX_COMPONENTS:
            raise InputError(f"{p}.components", len(self.components),
                             f"at most {MAX_COMPONENTS} sinusoids")
        for i, c in enumerate(self.components):
            c.validate(f"{p}.components[{i}]")
        a = sum(c.accel for c in self.components)
        if a >= G:
            raise InputError(f"{p}.components", f"peak acceleration {a:.4g} m/s^2",
                             f"sum of A (2 pi f)^2 < g = {G} m/s^2",
                             why="the drum would throw the grains off")

    @property
    def peak_acceleration(self) -> float:
        return sum(c.accel for c in self.components)

    def table(self) -> list[tuple[float, float, float]]:
        """[(A [m], f [Hz], phase [rad]), ...]"""
        return [(c.A, float(c.frequency), float(c.phase)) for c in self.components]


# ----------------------------------------------------------------------------- numerics
@dataclass(frozen=True)
class Numerics:
    dt: float | None = None            # None: DT_SAFETY * Rayleigh, made commensurate with dumps
    dt_safety: float = DT_SAFETY
    skin: float | None = None          # m; None: SKIN_RULE * d_max
    contact_model: str = "hertz"
    tangential_model: str = "history"
    rolling_model: str = "cdt"
    seed: int = 32452843               # prime > 10000 (LIGGGHTS)

    def validate(self, p: str = "numerics") -> None:
        if self.dt is not None:
            check_range(f"{p}.dt", self.dt, 1e-9, 1e-2, lo_open=False, unit="s")   # 1e-9: 1/(rate dt) stays an int
        check_range(f"{p}.dt_safety", self.dt_safety, 0.0, 0.2)
        if self.skin is not None:
            check_range(f"{p}.skin", self.skin, 0.0, 0.05, unit="m")
        for n, allowed in (("contact_model", CONTACT_MODELS),
                           ("tangential_model", TANGENTIAL_MODELS),
                           ("rolling_model", ROLLING_MODELS)):
            if getattr(self, n) not in allowed:
                raise InputError(f"{p}.{n}", getattr(self, n), " | ".join(allowed))
        if (not isinstance(self.seed, int) or isinstance(self.seed, bool)
                or not 10000 < self.seed <= SEED_MAX or not is_prime(self.seed)):
            raise InputError(f"{p}.seed", self.seed,
                             f"a prime number with 10000 < seed <= {SEED_MAX} (LIGGGHTS: a C int)")


@dataclass(frozen=True)
class Schedule:
    """fill -> settle -> spin-up (until steady, detected in the run) -> record."""
    fill_chunk: float = 0.05           # s between insertion top-ups
    fill_max_chunks: int = 40
    settle: float = 0.3                # s with gravity, drum at rest
    spinup_chunk: float = 0.25         # s per steadiness test
    spinup_min_chunks: int = 2
    spinup_max_chunks: int = 40
    spinup_tol: float = 0.05           # |KE_k - KE_{k-1}| / KE_k below this ...
    spinup_consecutive: int = 2        # ... for this many chunks in a row = steady
    record: float = 1.0                # s with the oscillation on

    def validate(self, p: str = "schedule") -> None:
        for n in ("fill_chunk", "spinup_chunk", "record"):
            # lower bounds keep every step count >= 1 and finite (1e-320 s divided by 0)
            check_range(f"{p}.{n}", getattr(self, n), 1e-4, 1e4, lo_open=False, unit="s")
        check_range(f"{p}.settle", self.settle, 0.0, 1e4, lo_open=False, unit="s")
        check_range(f"{p}.spinup_tol", self.spinup_tol, 0.0, 1.0)
        for n, lo in (("fill_max_chunks", 1), ("spinup_min_chunks", 1),
                      ("spinup_max_chunks", 1), ("spinup_consecutive", 1)):
            v = getattr(self, n)
            if not isinstance(v, int) or not lo <= v <= 100000:
                raise InputError(f"{p}.{n}", v, f"an integer {lo} <= {n} <= 100000")
        if self.spinup_max_chunks < self.spinup_min_chunks:
            raise InputError(f"{p}.spinup_max_chunks", self.spinup_max_chunks,
                             f">= spinup_min_chunks = {self.spinup_min_chunks}")


@dataclass(frozen=True)
class Output:
    dump_rate: float = 500.0           # dumps per simulated second (camera fps)
    checkpoint_interval: float = 0.5   # s of simulated time between restarts in record
    thermo_interval: float = 0.01      # s
    mesh_dump: bool = True             # dump mesh/stl at every dump (engine's drum position)
    # contact snapshots (dump local of compute pair/gran/local) per simulated second in the
    # record phase; None = none. dump_rate / contact_rate must be an integer
    contact_rate: float | None = None

    def validate(self, p: str = "output") -> None:
        check_range(f"{p}.dump_rate", self.dump_rate, 1.0, 1e6, lo_open=False, unit="1/s")
        check_range(f"{p}.checkpoint_interval", self.checkpoint_interval, 1e-4, 1e4,
                    lo_open=False, unit="s")
        check_range(f"{p}.thermo_interval", self.thermo_interval, 1e-6, 1e4, lo_open=False,
                    unit="s")
        if not isinstance(self.mesh_dump, bool):
            raise InputError(f"{p}.mesh_dump", self.mesh_dump, "true | false")
        if self.contact_rate is not None:
            check_range(f"{p}.contact_rate", self.contact_rate, 0.0, self.dump_rate,
                        unit="1/s")
            k = self.dump_rate / self.contact_rate
            if abs(k - round(k)) > 1e-9 * k:
                raise InputError(f"{p}.contact_rate", self.contact_rate,
                                 f"dump_rate / k for an integer k >= 1 (dump_rate = "
                                 f"{self.dump_rate:g} 1/s)")


# ----------------------------------------------------------------------------- time step
def rayleigh_limit_fraction() -> float:
    """dt above this fraction of the Rayleigh time is refused."""
    return 0.2


@dataclass(frozen=True)
class Spec:
    name: str = "unnamed"
    grains: Grains = field(default_factory=Grains)
    scene: DrumSlab | InclinedLayer = field(default_factory=DrumSlab)
    forcing: Forcing = field(default_factory=Forcing)
    numerics: Numerics = field(default_factory=Numerics)
    schedule: Schedule = field(default_factory=Schedule)
    output: Output = field(default_factory=Output)

    def __post_init__(self):
        self.validate()

    def continuum_input(self) -> dict:
        """What the continuum takes from a spec, in ``flow_state.json``'s schema (the one small
        file the harness writes for it; ``continuum.dem_input.law_from_doc``) without the
        measured part: name, scene, forcing [[A m, f Hz, phase rad], ...], record_s, d (the
        volume-weighted mean diameter) and, for a layer, its theta [rad] and h = depth [m]."""
        doc = {"name": self.name, "scene": self.scene.kind,
               "forcing": [list(c) for c in self.forcing.table()],
               "record_s": float(self.schedule.record), "d": float(self.grains.d_mean)}
        if self.scene.kind == "layer":
            doc.update(theta=float(self.scene.theta), h=float(self.scene.depth))
        return doc

    # ---- validation
    def validate(self) -> None:
        import unicodedata
        if not isinstance(self.name, str) or not self.name or any(
                c in self.name for c in "/\\ \t\n") or len(self.name.encode("utf-8", "surrogatepass")) > 100 \
                or any(unicodedata.category(c)[0] == "C" for c in self.name):
            raise InputError("name", self.name, "a non-empty word of at most 100 bytes (UTF-8) "
                             "without spaces, slashes or control characters")
        self.grains.validate()
        self.scene.validate(self.grains)
        self.forcing.validate()
        self.numerics.validate()
        self.schedule.validate()
        self.output.validate()
        from harness.dem import rayleigh as ts
        lim = ts.dt_limit(self)
        dt = self.dt
        if dt > lim:
            raise InputError("numerics.dt", dt, f"0 < dt <= {lim:.4g} s",
                             why=f"above {rayleigh_limit_fraction():g} x Rayleigh time "
                                 f"{ts.rayleigh_time(self):.4g} s or 0.2 x Hertz time")
        n = 1.0 / (self.output.dump_rate * dt)
        if abs(n - round(n)) > 1e-6 * n or round(n) < 1:
            raise InputError("output.dump_rate", self.output.dump_rate,
                             f"1/(dump_rate*dt) an integer >= 1 (dt = {dt:.6g} s)",
                             why=f"1/(dump_rate*dt) = {n:.6g}")
        if self.scene.kind == "drum" and self.slab_length > 0.5 * self.scene.radius * 20:
            raise InputError("scene.length", self.slab_length, "<= 10 drum radii")

    # ---- resolved quantities (documented rules)
    @property
    def slab_length(self) -> float:
        """Drum: the periodic slab length; layer: lx."""
        s = self.scene
        v = s.length if s.kind == "drum" else s.lx
        return float(v) if v is not None else SLAB_RULE_DIAMETERS * self.grains.d_max

    @property
    def layer_ly(self) -> float:
        v = getattr(self.scene, "ly", None)
        return float(v) if v is not None else SLAB_RULE_DIAMETERS * self.grains.d_max

    @property
    def skin(self) -> float:
        v = self.numerics.skin
        return float(v) if v is not None else SKIN_RULE * self.grains.d_max

    @property
    def dt(self) -> float:
        if self.numerics.dt is not None:
            return float(self.numerics.dt)
        from harness.dem import rayleigh as ts
        return ts.recommended_dt(self)

    @property
    def dump_every(self) -> int:
        return int(round(1.0 / (self.output.dump_rate * self.dt)))

    # ---- TOML
    def to_dict(self) -> dict:
        return _to_dict(self)

    def to_toml(self) -> str:
        import tomli_w
        return tomli_w.dumps(self.to_dict())

    @classmethod
    def from_dict(cls, d: dict) -> "Spec":
        return _spec_from_dict(d)

    @classmethod
    def from_toml(cls, src: str | Path) -> "Spec":
        """From a path (str ending in .toml or Path) or TOML text."""
        if isinstance(src, Path) or (isinstance(src, str) and "\n" not in src
                                     and src.endswith(".toml")):
            p = Path(src)
            if not p.is_file():
                raise InputError("spec", str(p), "an existing TOML file")
            try:
                text = p.read_text(encoding="utf-8")
            except UnicodeDecodeError as exc:
                raise InputError("spec", str(p), "a UTF-8 TOML file",
                                 f"byte {exc.start} is not UTF-8") from None
            except OSError as exc:
                raise InputError("spec", str(p), "a readable TOML file",
                                 exc.strerror or str(exc)) from None
        else:
            text = src
        if text.startswith("\ufeff"):         # a byte-order mark (Windows editors): not TOML's
            text = text[1:]
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError("spec", "<toml>", "valid TOML", why=str(exc)) from None
        if not isinstance(data.get("scene"), dict) or "kind" not in data["scene"]:
            # an empty file would otherwise run the whole default simulation
            raise InputError("scene.kind", "missing",
                             "a [scene] table with kind = \"drum\" or \"layer\"",
                             "an empty spec, or one without its scene kind, is refused")
        comps = data.get("forcing", {}).get("components") \
            if isinstance(data.get("forcing"), dict) else None
        if not comps and scene_requires_forcing(data["scene"].get("kind")):
            raise InputError("forcing.components", comps, "at least one [[forcing.components]] "
                             "(frequency and amplitude or peak_acceleration)",
                             "the drum must oscillate: the phase lag is the measurement")
        return cls.from_dict(data)

    def digest(self) -> str:
        return hashlib.sha256(self.to_toml().encode()).hexdigest()

    def replace(self, **changes) -> "Spec":
        """Dotted-path replace: spec.replace(**{"grains.friction": 0.3})."""
        d = self.to_dict()
        for k, v in changes.items():
            parts = k.split(".")
            cur = d
            for part in parts[:-1]:
                cur = cur.setdefault(part, {})
            cur[parts[-1]] = v
        return Spec.from_dict(d)


# ----------------------------------------------------------------------------- (de)serialise
def _to_dict(obj) -> Any:
    if dataclasses.is_dataclass(obj):
        out = {}
        for f in fields(obj):
            v = getattr(obj, f.name)
            if v is None:
                continue
            out[f.name] = _to_dict(v)
        return out
    if isinstance(obj, tuple):
        return [_to_dict(v) for v in obj]
    if isinstance(obj, float) and obj == int(obj) and abs(obj) < 1e15:
        return float(obj)
    return obj


_FLOAT, _INT = "float", "int"


def _coerce(fieldname: str, value, annotation: str):
    """Convert a TOML value to the field's type (ints accepted for floats)."""
    ann = str(annotation)
    if value is None:
        return None
    if "tuple[float" in ann:
        if not isinstance(value, list):
            raise InputError(fieldname, value, "a list of numbers")
        return tuple(_coerce(f"{fieldname}[{i}]", v, "float") for i, v in enumerate(value))
    if ann.startswith("float") or ann == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(fieldname, value, "a number")
        return float(value)
    if ann == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(fieldname, value, "an integer")
        return value
    if ann in ("bool", "bool | None"):
        if not isinstance(value, bool):
            raise InputError(fieldname, value, "true | false")
        return value
    if ann == "str":
        if not isinstance(value, str):
            raise InputError(fieldname, value, "a string")
        return value
    return value


def _build(cls, d: dict, prefix: str, skip: tuple = ()):
    if not isinstance(d, dict):
        raise InputError(prefix, d, "a TOML table")
    names = {f.name: f for f in fields(cls)}
    unknown = sorted(set(d) - set(names) - set(skip))
    if unknown:
        raise InputError(f"{prefix}.{unknown[0]}", d[unknown[0]],
                         f"one of the known keys: {', '.join(sorted(names))}",
                         why=f"unknown key(s) {unknown}")
    kw = {}
    for k, v in d.items():
        if k in skip:
            continue
        kw[k] = _coerce(f"{prefix}.{k}", v, names[k].type)
    return cls(**kw)


def _spec_from_dict(d: dict) -> Spec:
    if not isinstance(d, dict):
        raise InputError("spec", d, "a TOML document")
    top = {"name", "grains", "scene", "forcing", "numerics", "schedule", "output"}
    unknown = sorted(set(d) - top)
    if unknown:
        raise InputError(unknown[0], d[unknown[0]], f"one of the known keys: "
                         f"{', '.join(sorted(top))}", why=f"unknown key(s) {unknown}")
    grains = _build(Grains, d.get("grains", {}), "grains")
    sc = d.get("scene", {})
    kind = sc.get("kind", "drum") if isinstance(sc, dict) else None
    if kind not in SCENES:
        raise InputError("scene.kind", kind, " | ".join(SCENES))
    scene = _build(SCENES[kind], sc, "scene")
    fd = d.get("forcing", {})
    if not isinstance(fd, dict):
        raise InputError("forcing", fd, "a TOML table")
    unknown = sorted(set(fd) - {"components"})
    if unknown:
        raise InputError(f"forcing.{unknown[0]}", fd[unknown[0]], "components",
                         why=f"unknown key(s) {unknown}")
    comps = fd.get("components", [])
    if not isinstance(comps, list):
        raise InputError("forcing.components", comps, "an array of tables [[forcing.components]]")
    forcing = Forcing(tuple(_build(Sinusoid, c, f"forcing.components[{i}]")
                            for i, c in enumerate(comps)) if _has_freq(comps) else ())
    numerics = _build(Numerics, d.get("numerics", {}), "numerics")
    schedule = _build(Schedule, d.get("schedule", {}), "schedule")
    output = _build(Output, d.get("output", {}), "output")
    name = d.get("name", "unnamed")
    return Spec(name=name, grains=grains, scene=scene, forcing=forcing, numerics=numerics,
                schedule=schedule, output=output)


def _has_freq(comps: list) -> bool:
    for i, c in enumerate(comps):
        if not isinstance(c, dict) or "frequency" not in c:
            raise InputError(f"forcing.components[{i}].frequency", None,
                             "a frequency [Hz] > 0 for every component")
    return True


def load_spec(path: str | Path) -> Spec:
    return Spec.from_toml(Path(path))
