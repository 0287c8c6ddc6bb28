"""Benchmarks of the physics core; prints its figures (never run as timed tests).

    python benchmarks/bench_core.py

Each figure is the best of several repeats (wall time on a shared machine varies); ratios
quoted from one run compare things measured in that run. The propagator's figures are given
for the numpy path and the compiled path (numba, ``pip install "cablestation[fast]"``) side by
side; the compiled path is compiled (or loaded from its cache) before timing.
"""

import os
import subprocess
import sys
import time
import timeit
from dataclasses import replace
from pathlib import Path

import numpy as np

from cablestation import CablestationError, coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Case
from cablestation.caseio import load_case
from cablestation.core import kernel
from cablestation.nonlinear import SLICES, Model


def best(f, number, repeat=7):
    return min(timeit.repeat(f, number=number, repeat=repeat)) / number


def many_cables(base, n):
    """fig3's bodies with n cables spread round a 10 ft ring (same total stiffness)."""
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = 10 * 0.3048 * np.column_stack([np.zeros(n), np.cos(ang), np.sin(ang)])
    a = ring + [base.a[0, 0], 0, 0]
    b = ring + [base.b[0, 0], 0, 0]
    return Case(name=f"ring{n}", body1=base.body1, body2=base.body2, a=a, b=b,
                AE=np.full(n, base.AE[0] * 4 / n), l0=np.full(n, base.l0[0]), Omega=base.Omega)


def verdict(value, limit):
    return "met" if value <= limit else "NOT MET"


def row(label, numpy_value, compiled_value, limit, unit, note=""):
    """A figure of both paths against its target (<= limit, judged on the compiled path when
    there is one)."""
    c = "   (numba not installed)" if compiled_value is None else f"{compiled_value:10.3f}"
    best = numpy_value if compiled_value is None else compiled_value
    print(f"  {label:<58s} {numpy_value:10.3f} {c} {unit:<4s}  target <= {limit:g} {unit}{note}: "
          f"{verdict(best, limit)}")


def main():
    fig3 = load_case("fig3")
    compiled = propagator.compiled_kernel(Model(fig3))
    if compiled is None:
        print("cablestation core benchmarks (numba not importable: numpy path only)")
    else:
        import numba

        from cablestation import compiled as loader
        aot = loader.aot_path()
        route = (f"the propagator's loop compiled ahead of time, {aot}" if loader.sampler() is not compiled.sample
                 else f"no ahead-of-time module ({(aot.parent / 'failed').read_text().strip()}): numba's cache")
        print(f"cablestation core benchmarks (numba {numba.__version__}; compiled kernel cached in "
              f"{os.path.dirname(compiled.__file__)}; {route}); load average {os.getloadavg()[0]:.2f}")
    print(f"  {'figure':<58s} {'numpy':>10s} {'compiled':>10s}")
    for case, limit, note in ((fig3, 2.0, " called from Python"), (many_cables(fig3, 1000), 25.0, "")):
        e = eqm.solve(case)
        model = Model(case)
        y = coords.state_from_q(e, case.Omega, np.full(9, 0.01), np.full(9, 0.001))
        t_np = best(lambda model=model, y=y: model.rhs(0.0, y), 2000)
        t_c = None
        if compiled is not None:
            m = model
            P = kernel.params(m.Omega, m.m, m.tension_only, m.damped, m.I1, m.I2, m.T_ext, m.a, m.b, m.AE, m.l0, m.c,
                              m.l0dot, m.alive, m.t_ref)
            np.testing.assert_allclose(compiled.rhs(0.0, y, P), model.rhs(0.0, y), rtol=1e-12, atol=1e-9)
            t_c = best(lambda P=P, y=y: compiled.rhs(0.0, y, P), 20000)
        row(f"rhs, N = {case.N}", t_np * 1e6, None if t_c is None else t_c * 1e6, limit, "us", note)
    t = best(lambda: eqm.solve(fig3), 20)
    print(f"  equilibrium solve, fig3: {t * 1e3:.2f} ms   (target <= 5 ms: {verdict(t, 5e-3)})")
    corpus_times()

    e = eqm.solve(fig3)
    paths = [False] + ([True] if compiled is not None else [])

    def start(scenario, case=fig3):
        q0, qdot0 = responses.initial_q(e, case.scenario(scenario))
        y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
        return y0, propagator.tolerance_scale(case, e, y0)

    def integrate(case, y0, scale, rtol, grid, path):
        prop = propagator.Propagator(Model(case), 0.0, y0, rtol, scale, compiled=path)
        t0 = time.perf_counter()
        Y = prop.run(grid)
        return time.perf_counter() - t0, Y, prop

    def timed(case, y0, scale, rtol, grid, repeat):
        out = {}
        for path in paths:
            runs = [integrate(case, y0, scale, rtol, grid, path) for _ in range(repeat)]
            out[path] = (min(r[0] for r in runs), runs[0][1], runs[0][2])
        return out

    sep = lambda Y: np.linalg.norm(Y[:, SLICES.R], axis=1)      # noqa: E731
    y0, scale = start("case1")
    grid = responses.time_grid(300.0, 0.1)
    r = timed(fig3, y0, scale, 1e-10, grid, 5)
    row("Case I, 300 s, rtol 1e-10, outputs every 0.1 s (warm)", r[False][0] * 1e3,
        r[True][0] * 1e3 if True in r else None, 10, "ms")
    print(f"      rhs evaluations: numpy {r[False][2].nfev}" + (f", compiled {r[True][2].nfev}" if True in r else ""))

    grid = responses.time_grid(3000.0, 0.5)
    r = timed(fig3, y0, scale, 1e-10, grid, 2)
    ref = integrate(fig3, y0, scale, 1e-13, grid, paths[-1])[1]
    row("Case I, 3000 s, rtol 1e-10, outputs every 0.5 s", r[False][0], r[True][0] if True in r else None, 0.1, "s")
    for path in paths:
        err = np.abs(sep(r[path][1]) - sep(ref)).max()
        print(f"      {'compiled' if path else 'numpy'}: separation error against rtol 1e-13: "
              f"{err:.2e} m (target <= 1e-8 m: {verdict(err, 1e-8)})")

    y0, scale = start("case2")
    grid = responses.time_grid(300.0, 0.1)
    r = timed(fig3, y0, scale, 1e-10, grid, 1)
    ref = integrate(fig3, y0, scale, 1e-13, grid, paths[-1])[1]
    two_sided = replace(fig3, tension_only=False)
    r2 = integrate(two_sided, y0, scale, 1e-10, grid, False)[2]
    for path in paths:
        p = r[path][2]
        print(f"  Case II, 300 s, rtol 1e-10 ({'compiled' if path else 'numpy'} path): {p.nfev} rhs evaluations, "
              f"{p.events} kinks, {r[path][0]:.3f} s   (target <= 15000: {verdict(p.nfev, 15000)}; same run with "
              f"two-sided cables: {r2.nfev}); separation error against rtol 1e-13: "
              f"{np.abs(sep(r[path][1]) - sep(ref)).max():.2e} m")

    command = [sys.executable, "-m", "cablestation.cli", "simulate", "fig3", "--scenario", "case1",
               "--t-end", "3000", "--dt", "0.5"]
    walls = {}
    for path in paths:
        env = {**os.environ, "CABLESTATION_NUMBA": "1" if path else "0"}
        w = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL)
            w.append(time.perf_counter() - t0)
        walls[path] = min(w)
    row("cablestation simulate fig3 --scenario case1 --t-end 3000", walls[False], walls.get(True), 0.7, "s",
        " wall (best of 3)")

    y0, scale = start("case1")
    grid = responses.time_grid(300.0, 0.1)
    for path in paths:
        t_free = min(integrate(fig3, y0, scale, 1e-10, grid, path)[0] for _ in range(3))
        prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale, compiled=path)
        t0 = time.perf_counter()
        for tk in grid[1:]:
            prop.advance(tk)
        t_adv = time.perf_counter() - t0
        print(f"  Case I stepped to each 0.1 s point without passing it (as the FMU does), "
              f"{'compiled' if path else 'numpy'}: {t_adv * 1e3:.1f} ms, {prop.nfev} rhs evaluations; "
              f"{t_adv / t_free:.1f}x the free run")


def corpus_times(size=200, seed=7):
    """Solve times over the generated design corpus of tests/test_design_space.py (one run each)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from design_corpus import corpus
    times, continued, failed = [], 0, []
    for case in corpus(size, seed=seed):
        t0 = time.perf_counter()
        try:
            e = eqm.solve(case)
        except CablestationError as exc:
            failed.append(f"{case.name}: {type(exc).__name__}")
            continue
        times.append(time.perf_counter() - t0)
        continued += e.continuation_steps > 0
    times = np.array(times)
    worst = int(np.argmax(times))
    print(f"  equilibrium solve, generated corpus of {size} designs (seed {seed}): {len(times)} solved, "
          f"{len(failed)} failed {failed}; median "
          f"{np.median(times) * 1e3:.1f} ms, 90th percentile {np.percentile(times, 90) * 1e3:.0f} ms, worst "
          f"{times[worst] * 1e3:.0f} ms; {continued} needed continuation")


if __name__ == "__main__":
    main()
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")
