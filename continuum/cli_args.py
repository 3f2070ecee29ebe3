"""Options shared by the ``drumrheo continuum`` commands, and their one JSON printer."""
from __future__ import annotations

import argparse

from .io import to_json
from .params import G


def emit(obj) -> None:
    """One JSON object on one line (NaN/inf as null)."""
    print(to_json(obj), flush=True)


def add_layer_args(p: argparse.ArgumentParser, theta_default: float | None = 23.0) -> None:
    """The layer's parameters, shared by every continuum command (SI units, theta in deg)."""
    g = p.add_argument_group("layer")
    g.add_argument("--d", type=float, default=2e-3, help="grain diameter [m] (2e-3)")
    g.add_argument("--theta", type=float, default=theta_default, help="inclination [deg] (23)")
    g.add_argument("--h", type=float, default=10e-3, help="flowing-layer thickness [m] (10e-3)")
    g.add_argument("--mu-s", type=float, default=0.38, help="static friction mu_s (0.38)")
    g.add_argument("--mu-2", type=float, default=0.60, help="limiting friction mu_2 (0.60)")
    g.add_argument("--i0", type=float, default=0.279, help="I0 of the mu(I) law (0.279)")
    g.add_argument("--rho-p", type=float, default=2500.0, help="grain density [kg/m^3] (2500)")
    g.add_argument("--phi", type=float, default=0.6,
                   help="solid fraction in P = phi rho_p g z cos(theta) (0.6; 1 = the paper's convention)")
    g.add_argument("--g", type=float, default=G, help=f"gravity [m/s^2] ({G})")


def layer_from_args(args):
    from .params import LayerParams
    return LayerParams(d=args.d, theta_deg=args.theta, h=args.h, mu_s=args.mu_s, mu_2=args.mu_2,
                       i0=args.i0, rho_p=args.rho_p, phi=args.phi, g=args.g)
