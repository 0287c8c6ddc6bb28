"""The ``cablestation`` command: thin, prints what the layers return (SI units, radians)."""

import argparse
import csv
import json
import sys

import numpy as np

from . import equilibrium as eqm
from . import linear, responses
from .case import Q_NAMES
from .caseio import load_case
from .errors import CablestationError, CaseError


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
    its = f"{e.iterations} Newton iteration" + ("" if e.iterations == 1 else "s")
    print(f"Equilibrium of {case.name} ({its}, scaled residual {e.residual_norm:.1e})")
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
    t = responses.time_grid(args.t_end if args.t_end is not None else scenario.t_end, args.dt)
    q0, qdot0 = responses.initial_q(e, scenario)
    if args.model == "linear":
        r = responses.simulate_linear(linear.linearize(case, e), q0, qdot0, t)
    else:
        r = responses.simulate_nonlinear(case, e, q0, qdot0, t, rtol=args.rtol)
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


def _say(msg):
    print(msg, flush=True)


def _comparison_lines(diff):
    out = []
    for key, (mx, rms) in diff.items():
        if key == "distance":
            out.append(f"    distance: max {mx / FT:.4f} ft, RMS {rms / FT:.4f} ft ({mx:.4f} m, {rms:.4f} m)")
        else:
            out.append(f"    {key}: max {np.degrees(mx):.4f} deg, RMS {np.degrees(rms):.4f} deg")
    return out


def cmd_modes(args):
    from . import studies
    case = load_case(args.case)
    lm = linear.linearize(case)
    modes, rows = studies.mode_table(lm)
    print(f"Modes of {case.name} (linear model, eq 87)")
    print("  mode  frequency [rad/s]  period [s]  dominant motion (share of modal kinetic energy)")
    for i, (w, period, text) in enumerate(rows, 1):
        print(f"  {i:4d}  {w:17.6f}  {period:10.2f}  {text}")
    print(f"  + {modes.rigid_count} zero eigenvalues: the rigid turn of the whole system about z; "
          + ("UNSTABLE" if modes.unstable else "no eigenvalue with positive real part"))
    if args.plot:
        from . import plots
        print(f"wrote {plots.mode_shapes(args.plot, lm, rows, title=f'{case.name}: mode shapes')}")


def cmd_compare(args):
    case = load_case(args.case)
    e = eqm.solve(case)
    sc = case.scenario(args.scenario)
    t = responses.time_grid(args.t_end if args.t_end is not None else sc.t_end, args.dt)
    q0, qdot0 = responses.initial_q(e, sc)
    nl = responses.simulate_nonlinear(case, e, q0, qdot0, t, rtol=args.rtol)
    li = responses.simulate_linear(linear.linearize(case, e), q0, qdot0, t)
    diff = responses.compare(nl, li, e)
    if args.json:
        print(json.dumps({k: {"max": v[0], "rms": v[1]} for k, v in diff.items()}, indent=2))
    else:
        print(f"{case.name} {args.scenario}: linear minus nonlinear over {t[-1]:g} s "
              "(distance between centres; angles about body x, y; z angles from the CM line)")
        print("\n".join(_comparison_lines(diff)))
    if args.plot:
        from . import plots
        path = plots.time_responses(args.plot, nl, li, e, f"{case.name} {args.scenario}: {sc.description}")
        print(f"wrote {path}")


def parse_range(text):
    """'A:B:N' -> N values from A to B."""
    try:
        a, b, n = text.split(":")
        a, b, n = float(a), float(b), int(n)
    except ValueError:
        raise CaseError([f"--spin-rates: expected A:B:N (from, to, count), got {text!r}"]) from None
    if not (np.isfinite(a) and np.isfinite(b) and n >= 2):
        raise CaseError([f"--spin-rates: need finite A, B and N >= 2, got {text!r}"])
    values = np.linspace(a, b, n)
    if np.any(values == 0):
        raise CaseError(["--spin-rates: 0 is not a spinning equilibrium; leave it out of the range"])
    return values


def cmd_campbell(args):
    from . import studies
    case = load_case(args.case)
    result = studies.campbell(case, parse_range(args.spin_rates))
    print(f"Campbell diagram of {case.name}: modal frequencies [rad/s] against spin rate [rad/s]")
    for W, row, g, u in zip(result.spin_rates, result.frequencies, result.growth, result.unstable, strict=True):
        if np.all(np.isnan(row)):
            print(f"  {W:9.5f}  no equilibrium")
            continue
        freqs = " ".join(f"{w:8.4f}" for w in row if np.isfinite(w))
        print(f"  {W:9.5f}  {freqs}" + (f"   UNSTABLE (growth {g:.3g} 1/s)" if u else ""))
    ranges = _runs(result.spin_rates, result.unstable)
    print("unstable spin-rate ranges: " + (", ".join(f"{a:.5g}..{b:.5g} rad/s" for a, b in ranges) or "none"))
    if args.plot:
        from . import plots
        print(f"wrote {plots.campbell(args.plot, result, nominal=case.Omega, title=f'{case.name}: Campbell diagram')}")


def _runs(x, mask):
    """(first, last) x of each run of True in mask."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = x[i]
        if not m and start is not None:
            out.append((start, x[i - 1]))
            start = None
    if start is not None:
        out.append((start, x[-1]))
    return out


def cmd_validity(args):
    from . import studies
    case = load_case(args.case)
    vm = studies.validity_map(case, args.scenario)
    print(f"Validity map of {case.name}: the linear model's error against the nonlinear model over 300 s "
          "(largest |difference| / largest nonlinear excursion)")
    _print_validity(vm)
    if args.plot:
        from . import plots
        print(f"wrote {plots.validity(args.plot, vm, title=f'{case.name}: where the linear model holds')}")


def _print_validity(vm):
    print("      angular sweep (rates scaled, R at R_e): largest angle [deg] -> relative angle error")
    for amp, err in zip(vm.angular_amplitude, vm.angular_error, strict=True):
        print(f"        {np.degrees(amp):8.3f} deg -> {100 * err:7.2f} %")
    print(f"      radial sweep (rates kept; R - R_e in % of the stretch {vm.stretch / FT:.3f} ft) "
          "-> distance, angle errors")
    for f, d, a in sorted(zip(vm.radial_fraction, vm.radial_distance_error, vm.radial_angle_error, strict=True)):
        print(f"        {100 * f:7.1f} % -> {100 * d:7.2f} %, {100 * a:7.2f} %")
    for name, (f, d, a) in vm.marks.items():
        print(f"      {name}: R - R_e = {100 * f:.1f} % of the stretch -> distance error {100 * d:.1f} %, "
              f"angle error {100 * a:.1f} %")


def cmd_demo(args):
    """The paper's Fig. 3 case end to end: FMU, equilibrium, modes, Cases I and II (FMU against
    the linear model), validity map and Campbell diagram, with figures."""
    import time
    from pathlib import Path

    try:
        import fmpy  # noqa: F401
        import matplotlib  # noqa: F401
        import pythonfmu  # noqa: F401
    except ImportError as exc:
        raise CaseError([f"demo: needs the demo extras ({exc.name} is missing): "
                         "pip install 'cablestation[demo]'"]) from None
    from . import fmu, plots, studies
    start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    case = load_case("fig3")
    _say(f"cablestation demo: {case.description}; figures go to {out.resolve()}/")
    _say("[1/6] building the FMU ...")
    fmu_path = fmu.build(case, out / "CableStation.fmu")
    _say(f"      wrote {fmu_path}")
    _say("[2/6] equilibrium (eq 26, Newton-Raphson with the analytic Jacobian)")
    e = eqm.solve(case)
    _say(f"      R_e = {e.separation / FT:.3f} ft = {e.separation:.4f} m (paper: 190.68 ft); "
         f"largest angle {np.abs(np.r_[e.phi, e.theta]).max():.1e} rad; {e.iterations} Newton iteration"
         + ("" if e.iterations == 1 else "s"))
    _say(f"      tensions: {', '.join(f'{t:.1f}' for t in e.tensions)} N "
         f"({', '.join(f'{t / 4.4482216152605:.1f}' for t in e.tensions)} lbf)")
    lm = linear.linearize(case, e)
    modes, rows = studies.mode_table(lm)
    _say("[3/6] modes of the linear model (eq 87)")
    _say("      mode  freq [rad/s]  period [s]  dominant motion")
    for i, (w, period, text) in enumerate(rows, 1):
        _say(f"      {i:4d}  {w:12.5f}  {period:10.2f}  {text}")
    _say(f"      + {modes.rigid_count} zero eigenvalues (rigid turn about z); "
         + ("UNSTABLE" if modes.unstable else "stable: no eigenvalue with positive real part"))
    plots.mode_shapes(out / "modes.png", lm, rows, title="fig3: mode shapes")
    _say("[4/6] Cases I and II, 300 s: the FMU (nonlinear, through fmpy) against the linear model")
    outputs = [f"q[{i}]" for i in range(1, 10)] + [f"qdot[{i}]" for i in range(1, 10)] + ["separation"]
    for name, label in (("case1", "Case I (Fig. 4)"), ("case2", "Case II (Fig. 5)")):
        sc = case.scenario(name)
        q0, qdot0 = responses.initial_q(e, sc)
        start_values = {f"dq0[{i + 1}]": q0[i] for i in range(9)} | {f"dqdot0[{i + 1}]": qdot0[i] for i in range(9)}
        res, _ = fmu.run(fmu_path, stop_time=sc.t_end, step=0.1, outputs=outputs, start_values=start_values)
        t = np.asarray(res["time"])
        q = np.column_stack([res[f"q[{i}]"] for i in range(1, 10)])
        qd = np.column_stack([res[f"qdot[{i}]"] for i in range(1, 10)])
        nl = responses.Response(model="nonlinear", t=t, q=q, qdot=qd, separation=np.asarray(res["separation"]),
                               omega1=None, omega2=None, tensions=None)
        li = responses.simulate_linear(lm, q0, qdot0, t)
        diff = responses.compare(nl, li, e)
        dist, ang = diff["distance"][0], max(v[0] for k, v in diff.items() if k != "distance")
        _say(f"      {label}: R starts at {sc.separation / FT:.2f} ft; linear - nonlinear: distance max "
             f"{dist / FT:.4f} ft, angles max {np.degrees(ang):.4f} deg")
        for line in _comparison_lines(diff):
            _say("  " + line)
        plots.time_responses(out / f"{name}.png", nl, li, e, f"fig3 {label}: linear against nonlinear (FMU)")
    _say("[5/6] validity map: the linear model's error as the initial perturbation grows")
    vm = studies.validity_map(case, "case1")
    _print_validity(vm)
    plots.validity(out / "validity.png", vm, title="fig3: where the linear model holds")
    _say("[6/6] Campbell diagram: modal frequencies against spin rate")
    cb = studies.campbell(case, np.linspace(0.01, 0.9, 60))
    ranges = _runs(cb.spin_rates, cb.unstable)
    _say("      unstable spin-rate ranges: " + (", ".join(f"{a:.4g}..{b:.4g} rad/s" for a, b in ranges) or "none")
         + (f"; no equilibrium from {min(cb.failed):.4g} rad/s (the cables' centrifugal limit)" if cb.failed else ""))
    plots.campbell(out / "campbell.png", cb, nominal=case.Omega, title="fig3: Campbell diagram")
    figures = ("case1.png", "case2.png", "modes.png", "validity.png", "campbell.png")
    _say(f"figures: {', '.join(str(out / f) for f in figures)}")
    _say(f"done in {time.perf_counter() - start:.1f} s")


def _fmt(v):
    return "  ".join(f"{x: .6e}" for x in v)


def _run_args(s):
    """The arguments of a time response: case, scenario, span, output interval, tolerance."""
    s.add_argument("case")
    s.add_argument("--scenario", required=True)
    s.add_argument("--t-end", type=float, default=None, help="end time [s] (default: the scenario's)")
    s.add_argument("--dt", type=float, default=0.1, help="output interval [s]")
    s.add_argument("--rtol", type=float, default=1e-10, help="integrator relative tolerance")
    return s


def build_parser():
    from . import __version__
    p = argparse.ArgumentParser(prog="cablestation", description=__doc__)
    p.add_argument("--version", action="version", version=f"cablestation {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("equilibrium", help="solve the steady-spin equilibrium (eqs 26-29)")
    s.add_argument("case", help="bundled case name (e.g. fig3) or path to a TOML case file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_equilibrium)
    s = sub.add_parser("linearize", help="M, C, K about equilibrium (eqs 68-87) and modal frequencies")
    s.add_argument("case")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_linearize)
    s = _run_args(sub.add_parser("simulate", help="time response of a scenario, as CSV"))
    s.add_argument("--model", choices=["nonlinear", "linear"], default="nonlinear")
    s.add_argument("--out", help="CSV file (default: standard output)")
    s.set_defaults(func=cmd_simulate)
    s = _run_args(sub.add_parser("compare", help="linear against nonlinear for a scenario (Figs 4-5 quantities)"))
    s.add_argument("--plot", help="PNG file for the time responses")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_compare)
    s = sub.add_parser("modes", help="modal table and mode shapes of the linear model")
    s.add_argument("case")
    s.add_argument("--plot", help="PNG file for the mode shapes")
    s.set_defaults(func=cmd_modes)
    s = sub.add_parser("campbell", help="modal frequencies against spin rate, unstable ranges marked")
    s.add_argument("case")
    s.add_argument("--spin-rates", required=True, help="A:B:N in rad/s")
    s.add_argument("--plot", help="PNG file")
    s.set_defaults(func=cmd_campbell)
    s = sub.add_parser("validity", help="the linear model's error against perturbation size")
    s.add_argument("case")
    s.add_argument("--scenario", default="case1", help="scenario whose rates are swept (default case1)")
    s.add_argument("--plot", help="PNG file")
    s.set_defaults(func=cmd_validity)
    s = sub.add_parser("demo", help="the paper's Fig. 3 case end to end, with figures")
    s.add_argument("--out", default="cablestation-demo", help="output folder (default cablestation-demo/)")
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
