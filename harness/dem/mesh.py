"""Deterministic geometry files the decks read: the drum's STL and the layer's frozen base.

Drum: an ASCII STL of a regular ``facets``-gon prism around the x axis (centre y = z = 0),
x from 0 to the slab length L (the periodic box), every facet a rectangle spanning the
whole length split into two triangles (no seam at the periodic boundary), normals pointing
inward; with ``scene.end_caps`` also the two end discs (a closed drum, not periodic). The facet planes are tangent to the circle of radius R (vertices at R / cos(pi/n)),
so a grain never sees the wall closer than R to the axis.

Layer: a LIGGGHTS data file holding the box and the frozen rough base: a hexagonal lattice
of grains of diameter d_max (spacing ``base_spacing`` d_max, made commensurate with the
periodic lengths), centres jittered downward by up to ``base_jitter`` d_max with a seeded
PCG64 generator, so that the highest base centre plane is z = 0. Same spec -> same bytes.
"""
from __future__ import annotations

import math
from pathlib import Path

from continuum.tools.io import atomic_write_text


def _fmt(v: float) -> str:
    v = 0.0 if abs(v) < 1e-300 else v       # no "-0"
    return f"{v:.12e}"


def drum_triangles(radius: float, length: float, facets: int, end_caps: bool = False):
    """[(normal, (v0, v1, v2)), ...] with inward normals, counter-clockwise about them;
    ``end_caps``: also the discs x = 0 and x = L, each a fan of ``facets`` triangles from the
    axis to the prism's vertices (normals +x and -x)."""
    rv = radius / math.cos(math.pi / facets)
    tris = []
    if end_caps:
        for i in range(facets):
            a0 = 2 * math.pi * i / facets
            a1 = 2 * math.pi * (i + 1) / facets
            c0, c1 = (math.cos(a0), math.sin(a0)), (math.cos(a1), math.sin(a1))
            tris.append(((1.0, 0.0, 0.0), ((0.0, 0.0, 0.0), (0.0, rv * c0[0], rv * c0[1]),
                                           (0.0, rv * c1[0], rv * c1[1]))))
            tris.append(((-1.0, 0.0, 0.0), ((length, 0.0, 0.0), (length, rv * c1[0], rv * c1[1]),
                                            (length, rv * c0[0], rv * c0[1]))))
    for i in range(facets):
        a0 = 2 * math.pi * i / facets
        a1 = 2 * math.pi * (i + 1) / facets
        am = 0.5 * (a0 + a1)
        p00 = (0.0, rv * math.cos(a0), rv * math.sin(a0))
        p10 = (length, rv * math.cos(a0), rv * math.sin(a0))
        p01 = (0.0, rv * math.cos(a1), rv * math.sin(a1))
        p11 = (length, rv * math.cos(a1), rv * math.sin(a1))
        n = (0.0, -math.cos(am), -math.sin(am))
        tris.append((n, (p00, p10, p11)))
        tris.append((n, (p00, p11, p01)))
    return tris


def drum_stl_text(radius: float, length: float, facets: int = 120, end_caps: bool = False) -> str:
    lines = ["solid drum"]
    for n, tri in drum_triangles(radius, length, facets, end_caps):
        lines.append(f"  facet normal {_fmt(n[0])} {_fmt(n[1])} {_fmt(n[2])}")
        lines.append("    outer loop")
        for v in tri:
            lines.append(f"      vertex {_fmt(v[0])} {_fmt(v[1])} {_fmt(v[2])}")
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append("endsolid drum")
    return "\n".join(lines) + "\n"


def base_grains(lx: float, ly: float, d: float, spacing: float, jitter: float, seed: int,
                lateral: float | None = None):
    """Frozen base: (lx_used, ly_used, [(x, y, z), ...]). The lattice is made commensurate
    with (lx, ly) by stretching the spacing (<= half a cell), rows even for periodicity.
    ``lateral``: each centre also moves by uniform(-lateral/2, lateral/2) lattice cells in x
    and in y (wrapped into the periodic box); drawn after the vertical jitter, so the vertical
    jitter of a spec is the same with and without it."""
    import numpy as np
    s = spacing * d
    nx = max(2, int(round(lx / s)))
    ny = max(2, int(round(ly / (s * math.sqrt(3) / 2))))
    if ny % 2:
        ny += 1
    sx, sy = lx / nx, ly / ny
    rng = np.random.Generator(np.random.PCG64(seed))
    dz = rng.random(nx * ny) * jitter * d
    if lateral:
        dxy = (rng.random((nx * ny, 2)) - 0.5) * float(lateral)
    else:
        dxy = np.zeros((nx * ny, 2))
    pts = []
    k = 0
    for j in range(ny):
        for i in range(nx):
            x = ((i + 0.5 * (j % 2) + 0.25 + dxy[k, 0]) * sx) % lx
            y = ((j + 0.5 + dxy[k, 1]) * sy) % ly
            pts.append((x, y, -float(dz[k])))
            k += 1
    # the highest base centre defines z = 0
    ztop = max(p[2] for p in pts)
    pts = [(x, y, z - ztop) for x, y, z in pts]
    return lx, ly, pts


def layer_data_text(lx: float, ly: float, zlo: float, zhi: float, d: float, density: float,
                    pts, base_type: int = 3, ntypes: int = 3) -> str:
    out = ["LIGGGHTS data file: frozen rough base of the inclined layer (drumrheo)", "",
           f"{len(pts)} atoms", f"{ntypes} atom types", "",
           f"0 {_fmt(lx)} xlo xhi", f"0 {_fmt(ly)} ylo yhi", f"{_fmt(zlo)} {_fmt(zhi)} zlo zhi",
           "", "Atoms", ""]
    for k, (x, y, z) in enumerate(pts, start=1):
        out.append(f"{k} {base_type} {_fmt(d)} {_fmt(density)} {_fmt(x)} {_fmt(y)} {_fmt(z)}")
    return "\n".join(out) + "\n"



def write_drum_stl(spec, path: Path) -> Path:
    return atomic_write_text(path, drum_stl_text(spec.scene.radius, spec.slab_length,
                                            spec.scene.facets, bool(spec.scene.end_caps)))


def layer_geometry(spec) -> dict:
    """Box and base of the layer scene: lx, ly, zlo, zhi, base points."""
    g, sc = spec.grains, spec.scene
    d = g.d_max
    lx, ly, pts = base_grains(spec.slab_length, spec.layer_ly, d, sc.base_spacing,
                              sc.base_jitter, spec.numerics.seed, sc.base_lateral_jitter)
    zlo = min(p[2] for p in pts) - d
    zhi = 3.0 * sc.depth + 10 * d     # room for the loose insertion and dilation
    return {"lx": lx, "ly": ly, "zlo": zlo, "zhi": zhi, "points": pts, "d_base": d}


def write_layer_data(spec, path: Path) -> Path:
    geo = layer_geometry(spec)
    return atomic_write_text(path, layer_data_text(geo["lx"], geo["ly"], geo["zlo"], geo["zhi"],
                                              geo["d_base"], spec.grains.density,
                                              geo["points"]))
