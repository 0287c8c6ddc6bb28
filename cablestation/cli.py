"""The ``cablestation`` command: thin, prints what the layers return (SI units, radians).

Data go to standard output, messages (``wrote FILE``, progress, errors) to standard error, so
``cablestation compare fig3 --scenario case1 --json | jq`` always parses. Every error is one
line ``cablestation: error: ...`` and exit status 2; nothing prints a traceback. Modules are
imported by the command that needs them, so that short commands start fast.
"""

import argparse
import json
import os
import sys
from pathlib import Path

from .errors import CablestationError, InputError

DESCRIPTION = """\
Dynamics of a spinning space station tied to a counterweight by elastic cables.

Give a case (the bundled 'fig3', the paper's example, or your own TOML file) and ask for its
steady spin (equilibrium), its linear model and modes, a time response of a scenario, or the
linear model against the nonlinear one. 'cablestation demo' runs the paper's case end to end.
Output is SI (m, kg, N, s) and radians."""

EPILOG = """\
examples:
  cablestation equilibrium fig3
  cablestation scenarios fig3
  cablestation case fig3
  cablestation compare fig3 --scenario case2 --plot case2.png
  cablestation simulate fig3 --scenario case1 --t-end 60 --out case1.csv
  cablestation build-fmu fig3 -o CableStation.fmu"""


def _say(msg):
    """A progress or status message: standard error, at once."""
    print(msg, file=sys.stderr, flush=True)


def _wrote(path):
    _say(f"wrote {path}")


def _load(args):
    from .caseio import load_case
    return load_case(args.case)


def _station(args):
    from .api import Station
    return Station(_load(args))


def _output_path(path, option):
    """Refuse, before any work is done, an output file that cannot be written."""
    if path is None:
        return None
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{option}: {path} is a folder; give a file name")
    if not p.parent.is_dir():
        raise InputError(f"{option}: the folder {p.parent} does not exist")
    if not os.access(p.parent, os.W_OK):
        raise InputError(f"{option}: cannot write in the folder {p.parent} (permission denied)")
    return p


def _plot_path(path):
    if path is None:
        return None
    from . import plots
    return plots.check_path(_output_path(path, "--plot"))


def _equilibrium_dict(e, case):
    out = {"phi": e.phi.tolist(), "R": e.R.tolist(), "theta": e.theta.tolist(), "separation": e.separation,
           "tensions": e.tensions.tolist(), "slack": list(e.slack), "iterations": e.iterations,
           "stretch_iterations": e.stretch_iterations, "continuation_steps": e.continuation_steps,
           "residual_norm": e.residual_norm, "notes": list(e.notes)}
    if e.nodes is not None:
        from . import equilibrium as eqm
        out.update(tensions_b=e.tensions_b.tolist(), deflections=eqm.deflections(case, e).tolist(),
                   nodes=e.nodes.tolist())
    return out


def _solve(case, args):
    """equilibrium.solve with the command's --tol, --max-iter; --verbose: the history on stderr."""
    from . import equilibrium as eqm
    from .errors import ConvergenceError
    try:
        e = eqm.solve(case, tol=args.tol, max_iter=args.max_iter)
    except ConvergenceError as exc:
        if args.verbose:
            _say(exc.details())
        raise
    if args.verbose:
        _say("\n".join(f"  {label}: scaled residual {r:.3e}" for label, r in e.history))
    for note in e.notes:
        _say(f"cablestation: note: {note}")
    return e


def _compile_first():
    """Before the first compiled run on this machine, which compiles the fast path for a minute
    or so: say so on standard error, compile it, and show that it goes on."""
    if os.environ.get("CABLESTATION_NUMBA", "") == "0":
        return
    from . import compiled
    try:
        path = compiled.aot_path()
    except ImportError:          # no numba: the numpy path, nothing to compile
        return
    if path.is_file() or (path.parent / "failed").is_file():
        return
    _say("compiling the fast path (once per machine, about a minute)...")
    with _heartbeat():
        try:
            compiled.sampler()
        except (ImportError, OSError) as exc:       # the run takes the numpy path, as it would anyway
            _say(f"cablestation: note: the fast path is not available ({exc}); running on numpy")


def _count(n, word):
    return f"{n} {word}" + ("" if n == 1 else "s")


def cmd_equilibrium(args):
    # The solver directly rather than through Station: the facade imports scipy, which this
    # command does not need (it is the start-up benchmark's command).
    from . import report
    case = _load(args)
    e = _solve(case, args)
    if args.json:
        print(json.dumps(_equilibrium_dict(e, case), indent=2))
        return
    print(f"Equilibrium of {case.name}: {_count(e.iterations, 'Newton iteration')}, "
          f"{_count(e.continuation_steps, 'continuation step')}, "
          f"{_count(e.stretch_iterations, 'pre-stretch iteration')}; "
          f"largest force or torque imbalance {e.residual_norm:.1e} of the forces present (tol {e.tol:g})")
    print(f"  phi    {report.values(e.phi, 'angle', case)}")
    print(f"  R      {report.values(e.R, 'length', case)}")
    print(f"  theta  {report.values(e.theta, 'angle', case)}")
    print(f"  |R|    {report.quantity(e.separation, 'length', case)}")
    if e.nodes is not None:
        from . import equilibrium as eqm
        deflection = eqm.deflections(case, e)
    for i, t in enumerate(e.tensions, 1):
        if e.nodes is not None:
            print(f"  cable {i} tension {report.quantity(t, 'force', case)} at body 1, "
                  f"{report.quantity(e.tensions_b[i - 1], 'force', case)} at body 2; largest distance of a node "
                  f"from the chord {report.quantity(deflection[i - 1], 'length', case)}")
            continue
        print(f"  cable {i} tension {report.quantity(t, 'force', case)}" + ("  SLACK" if i - 1 in e.slack else ""))
    if e.slack:
        _say(f"warning: cables {[i + 1 for i in e.slack]} are slack at equilibrium")


def cmd_linearize(args):
    import numpy as np

    st = _station(args)
    lm, modes = st.linear, st.modes()
    if args.json:
        print(json.dumps({"q": list(lm.q_names), "M": lm.M.tolist(), "C": lm.C.tolist(), "K": lm.K.tolist(),
                          "frequencies": modes.distinct_frequencies().tolist(), "unstable": modes.unstable},
                         indent=2))
        return
    names = lm.q_names if lm.dim == 9 else (*lm.q_names[:9], f"the {(lm.dim - 9) // 3} cable nodes' x, y, z")
    print(f"Linear model of {st.case.name}: M q'' + C q' + K q = 0, q = ({', '.join(names)})")
    print("  mode  frequency [rad/s]  period [s]  dominant")
    for i, (w, dom) in enumerate(zip(modes.frequencies, modes.dominant, strict=False), 1):
        print(f"  {i:4d}  {w:17.6f}  {2 * np.pi / w:10.3f}  {dom}")
    print(f"  rigid-drift eigenvalues (rotation of the whole system about z): {modes.rigid_count}")
    print("  stability: " + ("UNSTABLE" if modes.unstable else "no eigenvalue with positive real part"))


def cmd_scenarios(args):
    case = _load(args)
    if not case.scenarios:
        print(f"{case.name} has no scenarios; add [scenario.NAME] tables to the case file")
        return
    print(f"Scenarios of {case.name} (for --scenario; t_end is the default of --t-end):")
    for name, sc in case.scenarios.items():
        start = f"R starts at {sc.separation:.6g} m" if sc.separation is not None else "R starts at R_e"
        inputs = [f"winch on cable {w.cable}" if w.cable != "all" else "winches on all cables" for w in sc.winch]
        inputs += [f"cable {c.cable} cut at {c.t:g} s" for c in sc.cut]
        print(f"  {name}: runs {sc.t_end:g} s; {start}" + "".join(f"; {x}" for x in inputs)
              + (f"; {sc.description}" if sc.description else ""))


def cmd_case(args):
    from . import report
    print("\n".join(report.case_lines(_load(args))))


def cmd_simulate(args):
    out = _output_path(args.out, "--out")
    st = _station(args)
    if args.model == "nonlinear":
        _compile_first()
    r = st.simulate(args.scenario, model=args.model, t_end=args.t_end, dt=args.dt, rtol=args.rtol)
    if out is None:
        r.to_csv(sys.stdout)
    else:
        r.to_csv(out)
        _say(f"wrote {len(r.t)} rows to {out}")


def _comparison_lines(diff, case):
    from . import report
    out = []
    for key, (mx, rms) in diff.items():
        kind = "length" if key == "distance" else "angle"
        out.append(f"    {key}: max {report.quantity(mx, kind, case, 4)}, RMS {report.quantity(rms, kind, case, 4)}")
    return out


def cmd_compare(args):
    plot = _plot_path(args.plot)
    st = _station(args)
    _compile_first()
    c = st.compare(args.scenario, t_end=args.t_end, dt=args.dt, rtol=args.rtol)
    if args.json:
        print(json.dumps({k: {"max": v[0], "rms": v[1]} for k, v in c.metrics.items()}, indent=2))
    else:
        print(f"{st.case.name} {args.scenario}: linear minus nonlinear over {c.nonlinear.t[-1]:g} s "
              "(distance between centres; angles about body x, y; z angles from the CM line)")
        print("\n".join(_comparison_lines(c.metrics, st.case)))
    if plot:
        from . import plots
        sc = st.scenario(args.scenario)
        _wrote(plots.time_responses(plot, c.nonlinear, c.linear, c.equilibrium,
                                    f"{st.case.name} {args.scenario}: {sc.description}", case=st.case))


def cmd_modes(args):
    from . import studies
    plot = _plot_path(args.plot)
    st = _station(args)
    modes, rows = studies.mode_table(st.linear)
    print(f"Modes of {st.case.name} (linear model, eq 87): all {2 * st.linear.dim} eigenvalues")
    print("\n".join(studies.eigenvalue_lines(st.linear, modes)))
    print("  stability: " + ("UNSTABLE" if modes.unstable else "no eigenvalue with positive real part"))
    if plot:
        from . import plots
        _wrote(plots.mode_shapes(plot, st.linear, rows, title=f"{st.case.name}: mode shapes"))


def parse_range(text):
    """'A:B:N' -> N values from A to B [rad/s]; InputError naming --spin-rates otherwise."""
    import numpy as np
    try:
        a, b, n = text.split(":")
        a, b, n = float(a), float(b), int(n)
    except ValueError:
        raise InputError(f"--spin-rates: expected A:B:N (from, to, count), got {text!r}") from None
    if not (np.isfinite(a) and np.isfinite(b) and n >= 2):
        raise InputError(f"--spin-rates: need finite A, B and N >= 2, got {text!r}")
    values = np.linspace(a, b, n)
    if np.any(values == 0):
        raise InputError("--spin-rates: 0 is not a spinning equilibrium; leave it out of the range")
    return values


def cmd_campbell(args):
    import numpy as np

    from . import equilibrium as eqm
    from . import report, studies
    rates = parse_range(args.spin_rates)
    plot = _plot_path(args.plot)
    case = _load(args)
    rate_unit = report.declared(case, "rate")
    if args.case_units:
        if rate_unit is None:
            raise InputError(f"--case-units: {case.name} declares no angle or time unit; give --spin-rates in rad/s")
        rates = rates * rate_unit[1]
    with _heartbeat():
        result = studies.spin_sweep(case, rates, tol=args.tol, max_iter=args.max_iter)
    extra = f" [rad/s] ({rate_unit[0]})" if rate_unit else " [rad/s]"
    print(f"Campbell diagram of {case.name}: modal frequencies [rad/s] against spin rate{extra}; the zero "
          "eigenvalues of the rigid motions are left out, overdamped modes show as -")
    print("  lines: " + "; ".join(f"{j + 1} {n}" for j, n in enumerate(result.names) if n))

    def spin(W):
        return f"  {W:9.5g}" + (f" ({W / rate_unit[1]:9.5g})" if rate_unit else "")

    for W, row, g, u in zip(result.spin_rates, result.frequencies, result.growth, result.unstable, strict=True):
        if W in result.no_equilibrium:
            print(f"{spin(W)}  no equilibrium (beyond the centrifugal limit {eqm.centrifugal_limit(case):.5g} rad/s)")
            continue
        if W in result.solver_failed:
            print(f"{spin(W)}  solver failed (try --max-iter, --tol)")
            continue
        freqs = " ".join(f"{w:8.4g}" if np.isfinite(w) else "       -" for w in row)
        print(f"{spin(W)}  {freqs}" + (f"   UNSTABLE (growth {g:.3g} 1/s)" if u else ""))
    for c in result.crossings:
        print(f"true crossing of lines {c.j + 1} and {c.k + 1} at {c.Omega:.6g} rad/s (their shapes pass through)")
    for c in result.avoided:
        print(f"avoided crossing of lines {c.j + 1} and {c.k + 1} at {c.Omega:.6g} rad/s, gap {c.gap:.3g} rad/s "
              "(the lines repel and exchange their shapes)")
    if result.refined:
        print(f"({_count(result.refined, 'spin rate')} added where the mode shapes did not decide the tracking)")
    ranges = _runs(result.spin_rates, result.unstable)
    print("unstable spin-rate ranges: " + (", ".join(f"{a:.5g}..{b:.5g} rad/s" for a, b in ranges) or "none"))
    if plot:
        from . import plots
        _wrote(plots.campbell(plot, result, nominal=case.Omega, title=f"{case.name}: Campbell diagram",
                              log=args.log))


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
    plot = _plot_path(args.plot)
    case = _load(args)
    if args.scenario is not None:
        case.scenario(args.scenario)             # an unknown name fails now, not after the sweep
    _compile_first()
    with _heartbeat():
        if args.workers is not None or args.scheduler:
            _require("distributed", extra="sweep")
            from .sweep import driver
            with driver.pool(args.workers, args.scheduler) as pool_map:
                vm = studies.validity_map(case, args.scenario, map=pool_map)
        else:
            vm = studies.validity_map(case, args.scenario)
    print(f"Validity map of {case.name}, scenario {vm.scenario}: the linear model's error against the nonlinear "
          f"model over {vm.t_end:g} s (largest |difference| / largest nonlinear excursion)")
    for line in _validity_lines(vm, case):
        print(line)
    if plot:
        from . import plots
        _wrote(plots.validity(plot, vm, title=f"{case.name}: where the linear model holds", case=case))


def _validity_lines(vm, case):
    import numpy as np

    from . import report
    out = ["      angular sweep (rates scaled, R at R_e): largest angle [deg] -> relative angle error"]
    for amp, err in zip(vm.angular_amplitude, vm.angular_error, strict=True):
        out.append(f"        {np.degrees(amp):8.3f} deg -> {100 * err:7.2f} %")
    stretch = report.quantity(vm.stretch, "length", case, 4)
    out.append(f"      radial sweep (rates kept; R - R_e in % of the stretch {stretch}) "
               "-> distance, angle errors")
    for f, d, a in sorted(zip(vm.radial_fraction, vm.radial_distance_error, vm.radial_angle_error, strict=True)):
        out.append(f"        {100 * f:7.1f} % -> {100 * d:7.2f} %, {100 * a:7.2f} %")
    for name, (f, d, a) in vm.marks.items():
        x = vm.marks_errors[name]
        out.append(f"      {name}: R - R_e = {100 * f:.1f} % of the stretch -> distance error "
                   f"{report.quantity(x['distance'], 'length', case, 3)} = {100 * d:.3g} % of the excursion "
                   f"{report.quantity(x['distance_excursion'], 'length', case, 3)}; angle error "
                   f"{report.quantity(x['angle'], 'angle', case, 3)} = {100 * a:.3g} % of the excursion "
                   f"{report.quantity(x['angle_excursion'], 'angle', case, 3)}")
        if x["distance_excursion"] < vm.distance_floor:
            out.append(f"        (the distance excursion is below the integration tolerance, rtol |R_e| = "
                       f"{report.quantity(vm.distance_floor, 'length', case, 3)}: its relative error tells nothing)")
    return out


class _heartbeat:
    """While a long step runs, say every few seconds on standard error that it still runs."""

    def __init__(self, every=3.0, indent="      "):
        self.every, self.indent = every, indent

    def __enter__(self):
        import threading
        import time
        self._stop = threading.Event()
        start = time.perf_counter()

        def beat():
            while not self._stop.wait(self.every):
                _say(f"{self.indent}... {time.perf_counter() - start:.0f} s")

        self._thread = threading.Thread(target=beat, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        return False


def _require(*modules, extra):
    """InputError naming the missing optional package and the extra that brings it."""
    import importlib.util
    for name in modules:
        if importlib.util.find_spec(name) is None:
            raise InputError(f"needs the {extra} extra ({name} is missing): pip install 'cablestation[{extra}]'")


def _fmu_path(path):
    p = _output_path(path, "-o/--out") if Path(path).parent.is_dir() else Path(path)
    if p.suffix != ".fmu":
        raise InputError(f"-o/--out: the FMU's file name must end in .fmu, got {path!r}")
    if p.exists() and not p.is_file():
        raise InputError(f"-o/--out: {path} exists and is not a file")
    return p


def cmd_build_fmu(args):
    _require("pythonfmu", extra="fmu")
    out = _fmu_path(args.out)
    from . import fmu
    if notice := fmu.cold_build_notice():
        print(f"cablestation: {notice}", file=sys.stderr, flush=True)
    path = fmu.build(args.case, out, scenario=args.scenario, with_reference=args.with_reference)
    _wrote(f"{path} ({fmu.describe(path)})" + (" and its reference files beside it" if args.with_reference else ""))


def cmd_demo(args):
    """The paper's Fig. 3 case end to end: FMU, equilibrium, modes, Cases I and II (FMU against
    the linear model), validity map and Campbell diagram, with figures."""
    import time

    import numpy as np

    _require("fmpy", "matplotlib", "pythonfmu", extra="demo")
    from . import equilibrium as eqm
    from . import fmu, plots, report, responses, studies
    from .api import Station
    from .caseio import load_case
    start = time.perf_counter()
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out: cannot create the folder {args.out}: {exc.strerror}") from None
    if not os.access(out, os.W_OK):
        raise InputError(f"--out: cannot write in the folder {args.out} (permission denied)")
    _compile_first()
    st = Station(load_case("fig3"))
    case = st.case
    print(f"cablestation demo: {case.description}; figures go to {out.resolve()}/", flush=True)
    print("[1/9] building the FMU ...", flush=True)
    if notice := fmu.cold_build_notice():
        print(f"      {notice}", file=sys.stderr, flush=True)
    fmu_path = fmu.build(case, out / "CableStation.fmu")
    print(f"      wrote {fmu_path} ({fmu.describe(fmu_path)})", flush=True)
    print("[2/9] equilibrium (eq 26, Newton-Raphson with the analytic Jacobian)")
    e = st.equilibrium
    print(f"      R_e = {report.quantity(e.separation, 'length', case)} (paper: 190.68 ft); "
          f"largest angle {np.abs(np.r_[e.phi, e.theta]).max():.1e} rad; {_count(e.iterations, 'Newton iteration')} "
          f"after {_count(e.stretch_iterations, 'pre-stretch iteration')}")
    print(f"      tensions: {report.values(e.tensions, 'force', case)}")
    lm = st.linear
    modes, rows = studies.mode_table(lm)
    print("[3/9] modes of the linear model (eq 87): all 18 eigenvalues")
    for line in studies.eigenvalue_lines(lm, modes):
        print("    " + line)
    print("      " + ("UNSTABLE" if modes.unstable else "stable: no eigenvalue with positive real part"), flush=True)
    plots.mode_shapes(out / "modes.png", lm, rows, title="fig3: mode shapes")
    print("[4/9] Cases I and II, 300 s: the FMU (nonlinear, through fmpy) against the linear model", flush=True)
    outputs = ([f"q[{i}]" for i in range(1, 10)] + [f"qdot[{i}]" for i in range(1, 10)] + ["separation"]
               + [f"omega1[{i}]" for i in (1, 2, 3)] + [f"omega2[{i}]" for i in (1, 2, 3)]
               + [f"tension[{k}]" for k in range(1, case.N + 1)])
    for name, label in (("case1", "Case I (Fig. 4)"), ("case2", "Case II (Fig. 5)")):
        sc = case.scenario(name)
        q0, qdot0 = st.initial_conditions(name)
        start_values = {f"dq0[{i + 1}]": q0[i] for i in range(9)} | {f"dqdot0[{i + 1}]": qdot0[i] for i in range(9)}
        _say(f"      running {label} through the FMU ...")
        with _heartbeat():
            res, _ = fmu.run(fmu_path, stop_time=sc.t_end, step=0.1, outputs=outputs, start_values=start_values)
        t = np.asarray(res["time"])

        def col(fmt, n, res=res):
            return np.column_stack([res[fmt.format(i)] for i in range(1, n + 1)])

        nl = responses.Response(model="nonlinear", t=t, q=col("q[{}]", 9), qdot=col("qdot[{}]", 9),
                               separation=np.asarray(res["separation"]), omega1=col("omega1[{}]", 3),
                               omega2=col("omega2[{}]", 3), tensions=col("tension[{}]", case.N))
        li = st.simulate(model="linear", t=t, q0=q0, qdot0=qdot0)
        diff = responses.compare(nl, li, e)
        dist, ang = diff["distance"][0], max(v[0] for k, v in diff.items() if k != "distance")
        print(f"      {label}: R starts at {report.quantity(sc.separation, 'length', case)}; linear - nonlinear: "
              f"distance max {report.quantity(dist, 'length', case, 4)}, "
              f"angles max {report.quantity(ang, 'angle', case, 4)}")
        for line in _comparison_lines(diff, case):
            print("  " + line, flush=True)
        plots.time_responses(out / f"{name}.png", nl, li, e, f"fig3 {label}: linear against nonlinear (FMU)", case=case)
    print("[5/9] validity map: the linear model's error as the initial perturbation grows", flush=True)
    _say("      sweeping pairs of 300 s runs (nonlinear and linear) ...")
    with _heartbeat():
        vm = studies.validity_map(case, "case1")
    for line in _validity_lines(vm, case):
        print(line)
    plots.validity(out / "validity.png", vm, title="fig3: where the linear model holds", case=case)
    print("[6/9] Campbell diagram: modal frequencies against spin rate", flush=True)
    cb = studies.spin_sweep(case, np.linspace(0.01, 0.9, 60))
    ranges = _runs(cb.spin_rates, cb.unstable)
    print("      unstable spin-rate ranges: " + (", ".join(f"{a:.4g}..{b:.4g} rad/s" for a, b in ranges) or "none")
          + (f"; no equilibrium beyond {eqm.centrifugal_limit(case):.4g} rad/s (the cables' centrifugal limit)"
             if cb.no_equilibrium else "")
          + (f"; solver failed at {len(cb.solver_failed)} rates" if cb.solver_failed else ""))
    plots.campbell(out / "campbell.png", cb, nominal=case.Omega, title="fig3: Campbell diagram")
    _demo_winches(st, out, plots, report, studies)
    _demo_heavy(case, out, plots, report)
    figures = ("case1.png", "case2.png", "modes.png", "validity.png", "campbell.png", "deploy.png", "cut.png",
               "heavy_cut.png")
    print(f"figures: {', '.join(str(out / f) for f in figures)}")
    print(f"done in {time.perf_counter() - start:.1f} s")


def _demo_winches(st, out, plots, report, studies):
    """Steps 7 and 8 of the demo: the bundled deploy and cut1 scenarios (docs/winches.md)."""
    import numpy as np

    case, e = st.case, st.equilibrium
    sc = case.scenario("deploy")
    w = sc.winch[0]
    payout = (f"paying out all cables from {report.quantity(w.l0[0], 'length', case, 4)} to "
              f"{report.quantity(w.l0[-1], 'length', case, 4)} in {report.quantity(w.t[-1] - w.t[0], 'time', case, 4)}")
    print(f"[7/9] deployment: {payout} (scenario deploy)", flush=True)
    r = st.simulate("deploy", dt=0.5)
    work = float(np.sum(0.5 * (r.winch_power[1:] + r.winch_power[:-1]) * np.diff(r.t)))
    drift = np.degrees(np.unwrap(np.arctan2(r.states[:, 8], r.states[:, 7])))[-1]
    print(f"      separation {report.quantity(r.separation[0], 'length', case)} -> "
          f"{report.quantity(r.separation[-1], 'length', case)}; a cable slack in "
          f"{plots.slack_share(r):.0%} of the samples (every 0.5 s); peak tension "
          f"{report.quantity(r.tensions.max(), 'force', case)}")
    print(f"      the winches' work {work / 1e3:.2f} kJ, E(end) - E(0) {(r.energy[-1] - r.energy[0]) / 1e3:.2f} kJ "
          f"(trapezoid on 0.5 s outputs; tests/test_winches.py checks the balance to 1e-9)")
    print(f"      R has turned {drift:.0f} deg in the spin frame: paying out slows the spin, H is kept (to "
          f"{np.abs(r.H - r.H[0]).max() / np.linalg.norm(r.H[0]):.1e} relative)")
    plots.deployment(out / "deploy.png", r, e, f"fig3 deploy: {payout}", case=case)
    print("[8/9] a cable breaks: cable 1 cut 10 s into Case I (scenario cut1)", flush=True)
    sc = case.scenario("cut1")
    r = st.simulate("cut1", dt=0.1)
    cut = sc.cut[0]
    after = studies.after_cut(case, [cut.cable], r.H[0][2])
    rest = [k for k in range(case.N) if k != cut.cable - 1]
    late = r.t > cut.t
    T = r.tensions[:, rest].max(axis=1)
    k_peak = int(np.argmax(np.where(late, T, -np.inf)))
    peak, t_peak, before = T[k_peak], r.t[k_peak], T[~late].max()
    e2 = after.equilibrium
    at_end = ("; the run's end: undamped, the motion after the cut does not settle, and later peaks are higher"
              if t_peak >= r.t[-1] - 0.01 * r.t[-1] else "")
    print(f"      peak tension in the remaining cables {report.quantity(peak, 'force', case)} at t = {t_peak:.4g} s of "
          f"{r.t[-1]:.4g} s = {peak / before:.3g} x the largest before the cut{at_end}")
    print(f"      the post-cut equilibrium's tensions: {report.values(e2.tensions, 'force', case)}")
    print(f"      new equilibrium (solved directly, same angular momentum): R_e = "
          f"{report.quantity(e2.separation, 'length', case)}, tilts phi = {report.values(e2.phi, 'angle', case)}, "
          f"theta = {report.values(e2.theta, 'angle', case)}, spin {report.quantity(after.Omega, 'rate', case)} "
          f"(was {report.quantity(case.Omega, 'rate', case)})")
    plots.cut(out / "cut.png", r, e, case.Omega, after, cut.t, cut.cable, "fig3 cut1: cable 1 breaks 10 s into Case I",
              case=case)


def _demo_heavy(case, out, plots, report):
    """Step 9 of the demo: the cut of scenario cut1 with cables of 200 kg in 10 segments each
    (docs/cables.md)."""
    import dataclasses

    import numpy as np

    from . import linear
    from .api import Station

    mass, segments = 200.0, 10
    heavy = dataclasses.replace(case, name=f"{case.name} with heavy cables", cable_mass=np.full(case.N, mass),
                                segments=np.full(case.N, segments), declared=None)
    st = Station(heavy)
    e = st.equilibrium
    print(f"[9/9] heavy cables: each cable {report.quantity(mass, 'mass', case)} in {segments} segments; "
          "cable 1 cut 10 s into Case I (scenario cut1)", flush=True)
    force = [report.quantity(v, "force", case) for v in (e.tensions[0], e.tensions_b[0],
                                                          e.segment_tensions[segments // 2])]
    print(f"      equilibrium: R_e = {report.quantity(e.separation, 'length', case)}; cable 1's tension {force[0]} at "
          f"body 1, {force[1]} at body 2, {force[2]} mid-cable")
    lm = st.linear
    modes = lm.modes()
    strings = [w for k, w in enumerate(modes.frequencies) if linear.string_mode(lm, modes.shapes[:, k])]
    print(f"      {len(modes.frequencies)} oscillatory modes: the bodies' and, from "
          f"{report.quantity(min(strings), 'rate', case, 4)}, {len(strings)} string and axial modes of the cables",
          flush=True)
    sc = heavy.scenario("cut1")
    t_end = 60.0
    r = st.simulate("cut1", t=np.arange(0.0, t_end + 0.05, 0.1))
    cut = sc.cut[0]
    rest = [k for k in range(heavy.N) if k != cut.cable - 1]
    before, after = r.t <= cut.t, r.t > cut.t
    d = [report.quantity(v, "length", case, 4) for v in (r.deflection[before][:, rest].max(),
                                                          r.deflection[after][:, rest].max(),
                                                          r.deflection[after][:, cut.cable - 1].max())]
    print(f"      surviving cables' largest deflection: {d[0]} before the cut, {d[1]} in the {t_end - cut.t:g} s "
          f"after it; the cut cable's chain swings {d[2]} from its chord")
    print(f"      angular momentum held to {np.abs(r.H - r.H[0]).max() / np.linalg.norm(r.H[0]):.1e}, energy after "
          f"the cut to {np.ptp(r.energy[after]) / abs(r.energy[after][0]):.1e} (relative)")
    plots.heavy_cut(out / "heavy_cut.png", r, cut.t, cut.cable,
                    f"{heavy.name}: cable {cut.cable} breaks {cut.t:g} s into Case I", case=case)


def cmd_sweep(args):
    _require("dask", "distributed", "pyarrow", extra="sweep")
    from . import sweep
    spec = sweep.load_sweep(args.sweep_file)
    _output_path(args.out, "--out")
    if args.plot:
        sweep.check_plot(spec, *args.plot[:3])
        _plot_path(args.plot[3])
    _compile_first()                             # once here, not in every worker at once
    result = sweep.run(spec, args.out, engine=args.engine, workers=args.workers, scheduler=args.scheduler,
                       chunk=args.chunk, timeout=args.timeout, quiet=args.quiet)
    _wrote(f"{result.out}: {result.total} points ({result.failed} with an error), {result.computed} computed in "
           f"{result.seconds:.1f} s")
    if args.plot:
        x, y, metric, path = args.plot
        _wrote(sweep.plot(result.out, x, y, metric, path))


CASE_HELP = ("the case: a bundled name ({names}) or the path of a TOML case file "
             "(see docs/case-files.md)")


def _case_arg(s, optional=False):
    from .cases import bundled_cases
    text = CASE_HELP.format(names=", ".join(bundled_cases()))
    if optional:
        s.add_argument("case", nargs="?", default="fig3", help=text + "; default: fig3")
    else:
        s.add_argument("case", help=text)


def _run_args(s):
    """The arguments of a time response: case, scenario, span, output interval, tolerance."""
    from .defaults import DT as DEFAULT_DT
    from .defaults import RTOL as DEFAULT_RTOL
    from .defaults import T_END
    _case_arg(s)
    s.add_argument("--scenario", required=True,
                   help="the initial condition: a scenario of the case (list them with 'cablestation scenarios CASE')")
    s.add_argument("--t-end", type=float, default=None, metavar="S",
                   help=f"end time [s]; default: the scenario's t_end ({T_END:g} s for a scenario that sets none)")
    s.add_argument("--dt", type=float, default=DEFAULT_DT, metavar="S",
                   help=f"output interval [s]; default: {DEFAULT_DT:g}")
    s.add_argument("--rtol", type=float, default=DEFAULT_RTOL, metavar="R",
                   help=f"relative tolerance of the nonlinear integration, 1e-14 to 1e-2; default: {DEFAULT_RTOL:g}")
    return s


def _json_arg(s, what):
    s.add_argument("--json", action="store_true", help=f"print {what} as JSON (SI units) instead of a table")


def _plot_arg(s, what):
    s.add_argument("--plot", metavar="FILE.png",
                   help=f"also draw {what} into this image file (png, pdf, svg...; needs matplotlib); default: none")


def _solver_args(s):
    """The equilibrium solver's options (equilibrium.solve's tol and max_iter)."""
    from .defaults import EQ_MAX_ITER as DEFAULT_MAX_ITER
    from .defaults import EQ_TOL as DEFAULT_TOL
    s.add_argument("--tol", type=float, default=DEFAULT_TOL, metavar="T",
                   help=f"relative tolerance of the force and torque balances; default: {DEFAULT_TOL:g}")
    s.add_argument("--max-iter", type=int, default=DEFAULT_MAX_ITER, metavar="N",
                   help=f"Newton iterations allowed per Newton run; default: {DEFAULT_MAX_ITER}")
    s.add_argument("--verbose", action="store_true", help="print the solver's iteration history on standard error")
    return s


def build_parser():
    from . import __version__
    p = argparse.ArgumentParser(prog="cablestation", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"cablestation {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name, help, func):
        s = sub.add_parser(name, help=help, description=help[0].upper() + help[1:] + ".")
        s.set_defaults(func=func)
        return s

    s = command("equilibrium", "solve the steady-spin equilibrium (eqs 26-29)", cmd_equilibrium)
    _case_arg(s)
    _json_arg(s, "the equilibrium")
    _solver_args(s)
    s = command("linearize", "the linear model M, C, K about the equilibrium (eqs 68-87) and its frequencies",
                cmd_linearize)
    _case_arg(s)
    _json_arg(s, "M, C, K and the frequencies")
    s = command("scenarios", "list the scenarios (initial conditions) of a case", cmd_scenarios)
    _case_arg(s)
    s = command("case", "every field of a case in SI, beside the units its file declares", cmd_case)
    _case_arg(s)
    s = _run_args(command("simulate", "time response of a scenario, as CSV", cmd_simulate))
    s.add_argument("--model", choices=["nonlinear", "linear"], default="nonlinear",
                   help="the nonlinear equations (eqs 1-15) or the linear model (eq 87); default: nonlinear")
    s.add_argument("--out", metavar="FILE.csv", help="CSV file to write; default: standard output")
    s = _run_args(command("compare", "the linear model against the nonlinear one for a scenario "
                          "(the quantities of Figs 4-5)", cmd_compare))
    _plot_arg(s, "both time responses and their difference")
    _json_arg(s, "the max and RMS differences")
    s = command("modes", "modal table and mode shapes of the linear model", cmd_modes)
    _case_arg(s)
    _plot_arg(s, "the mode shapes")
    s = command("campbell", "modal frequencies against spin rate, unstable ranges marked", cmd_campbell)
    _case_arg(s)
    s.add_argument("--spin-rates", required=True, metavar="A:B:N",
                   help="N spin rates from A to B, in rad/s (or, with --case-units, in the angle/time units the "
                        "case file declares), e.g. 0.01:0.8:100 (0 is not allowed)")
    s.add_argument("--case-units", action="store_true",
                   help="read A and B of --spin-rates in the case's declared rate unit (e.g. turn/min); default: rad/s")
    _plot_arg(s, "the Campbell diagram")
    s.add_argument("--log", action="store_true", help="logarithmic frequency axis in the plot; default: linear")
    _solver_args(s)
    s = command("validity", "the linear model's error against the size of the initial perturbation",
                cmd_validity)
    _case_arg(s)
    s.add_argument("--scenario", default=None,
                   help="scenario whose rates are swept; default: case1 if the case has it, else its first")
    _plot_arg(s, "the validity map")
    s.add_argument("--workers", type=int, metavar="N", help="run the map's simulations on a local dask cluster of N "
                   "worker processes (needs the sweep extra); default: in this process")
    s.add_argument("--scheduler", metavar="ADDRESS", help="run them on the dask cluster at ADDRESS instead; "
                   "default: none")
    s = command("build-fmu", "build the FMI 2.0 co-simulation FMU of a case (needs the fmu extra)", cmd_build_fmu)
    _case_arg(s, optional=True)
    s.add_argument("-o", "--out", default="dist/CableStation.fmu", metavar="FILE.fmu",
                   help="the FMU file to write (folders are created); default: dist/CableStation.fmu")
    s.add_argument("--scenario", default="default",
                   help="scenario giving the start values of dq0, dqdot0; default: the case's first (zeros if none)")
    s.add_argument("--with-reference", action="store_true",
                   help="also write <name>_ref.csv, _in.csv, _ref.opt and ReadMe.txt beside the FMU "
                        "(FMI cross-check layout)")
    s = command("sweep", "design sweep or Monte Carlo on dask.distributed, results as Parquet (needs the sweep "
                "extra)", cmd_sweep)
    s.add_argument("sweep_file", metavar="SWEEP.toml",
                   help="[grid] and/or [random] over the FMU's parameter names (see docs/sweeps.md)")
    s.add_argument("--out", required=True, metavar="FILE.parquet", help="results; an unfinished one is resumed")
    cluster = s.add_mutually_exclusive_group()
    cluster.add_argument("--workers", type=int, metavar="N", help="local worker processes; default: one per core")
    cluster.add_argument("--scheduler", metavar="ADDRESS",
                         help="a running dask scheduler, e.g. tcp://HOST:8786; default: none (a local cluster)")
    s.add_argument("--engine", choices=["library", "fmu"], default="library",
                   help="compute each point with the core or through the FMU (fmpy); default: library")
    s.add_argument("--plot", nargs=4, metavar=("X", "Y", "METRIC", "FILE.png"),
                   help="heat map of METRIC over parameters X and Y (Y = - for a line over X); default: none")
    s.add_argument("--chunk", type=int, metavar="N", help="points per task; default: about 8 tasks per worker, <= 50")
    s.add_argument("--timeout", type=float, metavar="S", help="wall-time limit of one point [s]; default: none")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s = command("demo", "the paper's Fig. 3 case end to end, with figures (needs the demo extra)", cmd_demo)
    s.add_argument("--out", default="cablestation-demo", metavar="DIR",
                   help="folder for the FMU and the figures (created); default: cablestation-demo")
    return p


def main(argv=None):
    """Run the command line; returns the exit status (0, or 2 after a one-line error on stderr)."""
    try:
        args = build_parser().parse_args(argv)
        args.func(args)
        sys.stdout.flush()
    except CablestationError as exc:
        print(f"cablestation: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader of our output went away (``| head``): stop quietly, as cat and git do. Point
        # stdout at devnull so that the interpreter's final flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"cablestation: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cablestation: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
