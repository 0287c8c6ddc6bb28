"""The ``cablestation`` command: thin, prints what the layers return (SI units, radians)."""

import argparse
import csv
import json
import sys

import numpy as np

from . import equilibrium as eqm
from . import linear, simulate
from .case import Q_NAMES
from .caseio import load_case
from .errors import CablestationError


def _equilibrium_dict(e):
    return {"phi": e.phi.tolist(), "R": e.R.tolist(), "theta": e.theta.tolist(), "separation": e.separation,
            "tensions": e.tensions.tolist(), "slack": list(e.slack), "iterations": e.iterations,
            "residual_norm": e.residual_norm}


def cmd_equilibrium(args):
    case = load_case(args.case)
    e = eqm.solve(case)
    if args.json:
        print(json.dumps(_equilibrium_dict(e), indent=2))
        return
    print(f"Equilibrium of {case.name} ({e.iterations} Newton iterations, scaled residual {e.residual_norm:.1e})")
    print(f"  phi    [rad]  {_fmt(e.phi)}")
    print(f"  R      [m]    {_fmt(e.R)}")
    print(f"  theta  [rad]  {_fmt(e.theta)}")
    print(f"  |R|    [m]    {e.separation:.6f}  ({e.separation / 0.3048:.4f} ft)")
    for i, t in enumerate(e.tensions, 1):
        print(f"  cable {i} tension [N] {t:.6g}" + ("  SLACK" if i - 1 in e.slack else ""))
    if e.slack:
        print(f"  warning: cables {[i + 1 for i in e.slack]} are slack at equilibrium")


def cmd_linearize(args):
    case = load_case(args.case)
    lm = linear.linearize(case)
    modes = lm.modes()
    freqs = modes.distinct_frequencies()
    if args.json:
        print(json.dumps({"q": list(Q_NAMES), "M": lm.M.tolist(), "C": lm.C.tolist(), "K": lm.K.tolist(),
                          "frequencies": freqs.tolist(), "unstable": modes.unstable}, indent=2))
        return
    print(f"Linear model of {case.name}: M q'' + C q' + K q = 0, q = ({', '.join(Q_NAMES)})")
    print("  mode  frequency [rad/s]  period [s]  dominant")
    for i, (w, dom) in enumerate(zip(modes.frequencies, modes.dominant, strict=False), 1):
        print(f"  {i:4d}  {w:17.6f}  {2 * np.pi / w:10.3f}  {dom}")
    print(f"  rigid-drift eigenvalues (rotation of the whole system about z): {modes.rigid_count}")
    print("  stability: " + ("UNSTABLE" if modes.unstable else "no eigenvalue with positive real part"))


def cmd_simulate(args):
    case = load_case(args.case)
    scenario = case.scenario(args.scenario)
    e = eqm.solve(case)
    t = simulate.time_grid(args.t_end if args.t_end is not None else scenario.t_end, args.dt)
    q0, qdot0 = simulate.initial_q(e, scenario)
    if args.model == "linear":
        r = simulate.simulate_linear(linear.linearize(case, e), q0, qdot0, t)
    else:
        r = simulate.simulate_nonlinear(case, e, q0, qdot0, t, rtol=args.rtol)
    header = (["time", "separation"] + list(Q_NAMES) + [f"omega1_{i}" for i in (1, 2, 3)]
              + [f"omega2_{i}" for i in (1, 2, 3)] + [f"tension_{i}" for i in range(1, case.N + 1)])
    table = np.column_stack([r.t, r.separation, r.q, r.omega1, r.omega2, r.tensions])
    out = open(args.out, "w", newline="") if args.out else sys.stdout
    try:
        writer = csv.writer(out)
        writer.writerow(header)
        writer.writerows([[repr(float(v)) for v in row] for row in table])
    finally:
        if args.out:
            out.close()
    if args.out:
        print(f"wrote {len(r.t)} rows to {args.out}", file=sys.stderr)


FT = 0.3048


def cmd_demo(args):
    """The paper's Fig. 3 case end to end: equilibrium, modes, Cases I and II, linear vs nonlinear."""
    import time
    start = time.perf_counter()
    case = load_case("fig3")
    e = eqm.solve(case)
    print(f"[1/3] {case.description}")
    print(f"      equilibrium: R_e = {e.separation:.4f} m = {e.separation / FT:.3f} ft (paper: 190.68 ft), "
          f"angles {np.abs(np.r_[e.phi, e.theta]).max():.1e} rad, {e.iterations} Newton iteration(s)")
    print(f"      cable tensions: {', '.join(f'{t:.1f}' for t in e.tensions)} N")
    lm = linear.linearize(case, e)
    modes = lm.modes()
    print("[2/3] modes of the linear model (eq 87)")
    print("      mode  freq [rad/s]  period [s]  dominant")
    for i, (w, dom) in enumerate(zip(modes.frequencies, modes.dominant, strict=True), 1):
        print(f"      {i:4d}  {w:12.5f}  {2 * np.pi / w:10.2f}  {dom}")
    print(f"      + {modes.rigid_count} zero eigenvalues (rigid turn about z); "
          + ("UNSTABLE" if modes.unstable else "stable (no eigenvalue with positive real part)"))
    print("[3/3] linear against nonlinear, 300 s (Figs 4-5): max |difference| (RMS)")
    for name in ("case1", "case2"):
        sc = case.scenario(name)
        q0, qdot0 = simulate.initial_q(e, sc)
        t = simulate.time_grid(sc.t_end, 0.1)
        nl = simulate.simulate_nonlinear(case, e, q0, qdot0, t, rtol=1e-10)
        li = simulate.simulate_linear(lm, q0, qdot0, t)
        d = simulate.compare(nl, li, e)
        dist = d["distance"]
        ang = max(v[0] for k, v in d.items() if k != "distance")
        print(f"      {name}: distance {dist[0] / FT:.4f} ft ({dist[1] / FT:.4f}); "
              f"largest angle difference {np.degrees(ang):.3f} deg")
    print(f"done in {time.perf_counter() - start:.1f} s")


def _fmt(v):
    return "  ".join(f"{x: .6e}" for x in v)


def build_parser():
    p = argparse.ArgumentParser(prog="cablestation", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("equilibrium", help="solve the steady-spin equilibrium (eqs 26-29)")
    s.add_argument("case", help="bundled case name (e.g. fig3) or path to a TOML case file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_equilibrium)
    s = sub.add_parser("linearize", help="M, C, K about equilibrium (eqs 68-87) and modal frequencies")
    s.add_argument("case")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_linearize)
    s = sub.add_parser("simulate", help="time response of a scenario, as CSV")
    s.add_argument("case")
    s.add_argument("--scenario", required=True)
    s.add_argument("--model", choices=["nonlinear", "linear"], default="nonlinear")
    s.add_argument("--t-end", type=float, default=None, help="end time [s] (default: the scenario's)")
    s.add_argument("--dt", type=float, default=0.1, help="output interval [s]")
    s.add_argument("--rtol", type=float, default=1e-10, help="integrator relative tolerance")
    s.add_argument("--out", help="CSV file (default: standard output)")
    s.set_defaults(func=cmd_simulate)
    s = sub.add_parser("demo", help="the paper's Fig. 3 case end to end")
    s.set_defaults(func=cmd_demo)
    return p


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except CablestationError as exc:
        print(f"cablestation: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
