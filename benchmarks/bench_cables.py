"""Heavy cables (issue 21, docs/cables.md): what explicit stepping costs, and whether an implicit
method would pay.

    PYTHONPATH=. python benchmarks/bench_cables.py            # the figures of docs/performance.md
    PYTHONPATH=. python benchmarks/bench_cables.py --quick    # shorter spans, for a smoke run

Prints, for fig3 with 1 kg cables of 20 segments (and the massless fig3 beside it):

1. Case I over 300 s on the compiled path and over a stated shorter span on the numpy path
   (RHS evaluations, wall time); nothing is extrapolated.
2. The RHS's cost at N = 4, M = 20: µs per evaluation called from Python on both paths, and
   the compiled loop's wall time per evaluation inside a run.
3. The stiff comparison: the compiled DOP853 against scipy's Radau and BDF (on the compiled
   RHS, called from Python; the Jacobian by scipy's sparse finite differences with
   ``jac_sparsity`` from the chain structure, :func:`jac_sparsity`), at the same local error
   test (the propagator's effective rtol and atol), on fig3 with 20 segments and on a 1 km
   steel tether (:func:`tether`), from the equilibrium with a kick (a scenario's dq and rates,
   the nodes at their equilibrium places: the chains' axial modes are excited as in a user's
   run) and with the same kick but the nodes moved and moving with the cable ends
   (:func:`quasi_static_nodes`: the chains' own modes barely excited). Accuracy is the largest
   error of the bodies' states (R, and the rates) and of the nodes' positions against the
   compiled DOP853 at rtol 1e-11, relative to each group's largest excursion. And fig3 with
   damped heavy cables (c_i = 50 N s/m: c_i M_i = 1000 N s/m per segment on 0.05 kg nodes),
   where the fast modes are truly stiff (they decay at ~1e4-1e5 /s).
"""

import argparse
import time
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp
from scipy.sparse import lil_matrix

from cablestation import chains as lumped
from cablestation import coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Body, Case, Scenario
from cablestation.caseio import load_case
from cablestation.nonlinear import SLICES, Model, node_slices
from cablestation.rotations import quat_to_A


def fig3_heavy(mass=1.0, segments=20):
    base = load_case("fig3")
    return replace(base, cable_mass=np.full(4, mass), segments=np.full(4, segments), declared=None)


def tether(segments=20):
    """A 1 km steel tether: E = 200 GPa, 5 mm diameter (A = 19.6 mm², AE = 3.93 MN), density
    7850 kg/m³ (154 kg), between two 10 t bodies (inertia diag(2, 3, 3.5) x 1e4 kg m²) on the
    x axis, attached 2 m from each centre, spun at Ω = 0.028 rad/s, which strains it by
    ~1.0e-3 (m Ω² r = 1e4 x 0.028² x 502 m = 3.9 kN = 1.0e-3 AE)."""
    A = np.pi / 4 * 0.005**2
    AE = 200e9 * A
    mass = 7850.0 * A * 1000.0
    body = Body(1e4, np.diag([2e4, 3e4, 3.5e4]))
    # 2 cm more separation (the tether is stretched by 1 m, a segment of 50 m by 5 cm: a kick
    # that leaves every segment taut) and 1e-4 rad/s of each body's rates
    kick = Scenario(dq=np.r_[0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0],
                    rates=np.r_[1e-4, 1e-4, 1e-4, 0.0, 0.0, 0.0, -1e-4, -1e-4, -1e-4], t_end=300.0)
    return Case(name="tether", body1=body, body2=body, a=np.array([[2.0, 0.0, 0.0]]), b=np.array([[-2.0, 0.0, 0.0]]),
                AE=np.array([AE]), l0=np.array([1000.0]), Omega=0.028, tension_only=True,
                cable_mass=np.array([mass]), segments=np.array([segments]), scenarios={"kick": kick})


def jac_sparsity(model):
    """Which RHS rows depend on which state components, from the chain structure (chains.py):
    the bodies' 20 rows on the bodies' state and every node (body 1's centre r1 = -(m2 R + Σ μ x)
    / (m1 + m2) moves every attachment: nodes' velocities too if damped); a node's position rows
    on its velocity; its velocity rows on itself and its neighbours along the chain, and, if a
    neighbour is an attachment, on the bodies' state and every node as the bodies' rows do."""
    ch = model.chains
    n = ch.n
    X, V = node_slices(n)
    size = model.size
    S = lil_matrix((size, size), dtype=bool)
    every = np.r_[0:20, X.start:X.stop, (V.start if model.damped else X.stop):V.stop]
    for r in range(20):
        S[r, every] = True
    N = ch.N
    for s in range(ch.S):
        pts = [ch.frm[s], ch.to[s]]
        nodes = [p - 2 * N for p in pts if p >= 2 * N]
        body = any(p < 2 * N for p in pts)
        for j in nodes:
            rows = range(V.start + 3 * j, V.start + 3 * j + 3)
            cols = [c for k in nodes for c in range(X.start + 3 * k, X.start + 3 * k + 3)]
            cols += [c for k in nodes for c in range(V.start + 3 * k, V.start + 3 * k + 3)]
            for r in rows:
                S[r, cols] = True
                if body:
                    S[r, every] = True
    for j in range(n):
        for k in range(3):
            S[X.start + 3 * j + k, V.start + 3 * j + k] = True
    return S.tocsr()


def check_sparsity(model, S, y, rng):
    """No RHS row moves under a component the structure leaves out (probed at y, twice)."""
    f0 = model.rhs(0.0, y)
    dense = S.toarray()
    for c in range(model.size):
        for _ in range(2):
            yp = y.copy()
            yp[c] += 1e-6 * (1.0 + abs(y[c])) * rng.uniform(0.5, 1.5)
            moved = model.rhs(0.0, yp) != f0
            assert not np.any(moved & ~dense[:, c]), f"column {c}: rows {np.flatnonzero(moved & ~dense[:, c])}"


def quasi_static_nodes(model, e, y):
    """y with each cable's nodes moved by, and moving with, the linear interpolation of its
    attachments' displacements and velocities (fixed point: r1 depends on the nodes)."""
    ch, y = model.chains, y.copy()
    X, V = node_slices(ch.n)
    ye = coords.state_from_q(e, model.Omega, np.zeros(9), np.zeros(9))
    Om = model.Omega
    start = ch.node_slices()
    for _ in range(20):
        pts, vel = [], []
        for s in (y, ye):
            A, B = quat_to_A(s[SLICES.quat1]), quat_to_A(s[SLICES.quat2])
            pts.append(lumped.points(ch, model.a, model.b, A, B, s[SLICES.R], s[X].reshape(ch.n, 3)))
            vel.append(lumped.point_velocities(ch, model.a, model.b, A, B, s[SLICES.Rdot], s[V].reshape(ch.n, 3),
                                               s[SLICES.omega1] - Om * A[:, 2], s[SLICES.omega2] - Om * B[:, 2]))
        old = y[X.start:V.stop].copy()
        for i in range(ch.N):
            k = ch.M[i] - 1
            if k == 0:
                continue
            w = (np.arange(1, k + 1) / ch.M[i])[:, None]
            d1, d2 = pts[0][i] - pts[1][i], pts[0][ch.N + i] - pts[1][ch.N + i]
            sl = slice(X.start + 3 * start[i], X.start + 3 * start[i + 1])
            y[sl] = (np.ravel(e.nodes)[3 * start[i]:3 * start[i + 1]].reshape(k, 3) + (1 - w) * d1 + w * d2).ravel()
            v1, v2 = vel[0][i], vel[0][ch.N + i]
            sl = slice(V.start + 3 * start[i], V.start + 3 * start[i + 1])
            y[sl] = ((1 - w) * v1 + w * v2).ravel()
        if np.array_equal(old, y[X.start:V.stop]):
            break
    return y


def errors(Y, ref, n):
    """Largest error of R, of the rates (ω1, Ṙ, ω2) and of the nodes' positions, each relative
    to its group's largest excursion from the first state over the reference run."""
    X, _ = node_slices(n)
    groups = {"R": SLICES.R, "rates": np.r_[4:7, 10:13, 17:20], "nodes": X}
    out = {}
    for k, g in groups.items():
        size = np.abs(ref[:, g] - ref[0, g]).max()
        out[k] = float(np.abs(Y[:, g] - ref[:, g]).max() / size)
    return out


def dop853(case, y0, scale, t, rtol, compiled=True):
    p = propagator.Propagator(Model(case), 0.0, y0, rtol, scale, compiled=compiled)
    w = time.perf_counter()
    Y = p.run(t)
    return Y, time.perf_counter() - w, p.nfev, p


def implicit(method, case, y0, scale, t, rtol, S):
    """scipy's ``method`` on the compiled RHS at the propagator's effective tolerances."""
    p = propagator.Propagator(Model(case), 0.0, y0, rtol, scale, compiled=True)
    k, P = p._k, p._P
    calls = [0]

    def f(tt, yy):
        calls[0] += 1
        return k.rhs(tt, yy, P)

    w = time.perf_counter()
    sol = solve_ivp(f, (t[0], t[-1]), y0, method=method, t_eval=t, rtol=p._rtol, atol=p.atol, jac_sparsity=S)
    wall = time.perf_counter() - w
    return sol.y.T if sol.success else None, wall, calls[0], sol


REF_RTOL = 1e-11
"""The reference runs' rtol (1e-13 is below what DOP853's error estimate resolves at 476 states:
rtol / sqrt(476) is held at 100 eps, and the steps shrink to the rounding's noise)."""


def stiff_comparison(label, case, scenario, span, rtol, spans_implicit):
    e = eqm.solve(case)
    model = Model(case)
    q0, qd0 = responses.initial_q(e, case.scenario(scenario))
    kicked = coords.state_from_q(e, case.Omega, q0, qd0)
    S = jac_sparsity(model)
    check_sparsity(model, S, kicked, np.random.default_rng(1))
    n = model.chains.n
    print(f"\n{label}: {case.N} cable(s), {model.chains.S} segments, {n} nodes, state {model.size}; "
          f"Jacobian nonzeros {S.nnz} ({S.nnz / model.size**2:.1%})")
    for start_name, y0 in (("kicked (nodes at equilibrium)", kicked),
                           ("kicked, nodes quasi-static", quasi_static_nodes(model, e, kicked))):
        scale = propagator.tolerance_scale(case, e, y0)
        t = np.linspace(0.0, span, 41)
        ref, wr, nr, _ = dop853(case, y0, scale, t, REF_RTOL)
        print(f"  start {start_name}: over {span:g} s, rtol {rtol:g} (reference: DOP853 rtol {REF_RTOL:g}, "
              f"{nr} evaluations, {wr:.2f} s)")
        Y, w, nf, _ = dop853(case, y0, scale, t, rtol)
        err = errors(Y, ref, n)
        print(f"    {'DOP853 compiled':18s} {w:8.2f} s {nf:9d} RHS   errors R {err['R']:.1e}  rates "
              f"{err['rates']:.1e}  nodes {err['nodes']:.1e}")
        for method in ("Radau", "BDF"):
            ts = spans_implicit
            tt = t[t <= ts + 1e-12]
            Yi, wi, ni, sol = implicit(method, case, y0, scale, tt, rtol, S)
            if Yi is None:
                print(f"    {method:18s} failed: {sol.message}")
                continue
            erri = errors(Yi, ref[:len(tt)], n)
            over = "" if ts >= span else f" (over the first {ts:g} s only: {wi:.2f} s there)"
            print(f"    {method:18s} {wi:8.2f} s {ni:9d} RHS   errors R {erri['R']:.1e}  rates "
                  f"{erri['rates']:.1e}  nodes {erri['nodes']:.1e}  Jacobians {sol.njev}, LU {sol.nlu}{over}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter spans (a smoke run)")
    args = ap.parse_args()
    q = args.quick
    case = fig3_heavy()
    e = eqm.solve(case)
    q0, qd0 = responses.initial_q(e, case.scenario("case1"))
    y0 = coords.state_from_q(e, case.Omega, q0, qd0)
    scale = propagator.tolerance_scale(case, e, y0)
    rtol = 1e-10
    T = 30.0 if q else 300.0
    t = responses.time_grid(T, 0.5)
    print(f"fig3, 1 kg cables of 20 segments (state {y0.size}), Case I, rtol {rtol:g}")
    dop853(case, y0, scale, t[:3], rtol)                      # compile and load outside the timing
    Y, w, nf, _ = dop853(case, y0, scale, t, rtol)
    print(f"  compiled path, 0-{T:g} s: {nf} RHS evaluations, {w:.2f} s wall ({w / nf * 1e6:.2f} µs per evaluation "
          "with the loop)")
    Tn = 0.5 if q else 1.0
    Yn, wn, nn, _ = dop853(case, y0, scale, t[t <= Tn], rtol, compiled=False)
    print(f"  numpy path, 0-{Tn:g} s only (too slow for {T:g} s; not extrapolated): {nn} RHS evaluations, "
          f"{wn:.2f} s wall ({wn / nn * 1e6:.0f} µs per evaluation with the loop); the compiled path to {Tn:g} s: "
          f"{dop853(case, y0, scale, t[t <= Tn], rtol)[2]} evaluations")
    base = load_case("fig3")
    eb = eqm.solve(base)
    yb = coords.state_from_q(eb, base.Omega, q0, qd0)
    Yb, wb, nb, _ = dop853(base, yb, propagator.tolerance_scale(base, eb, yb), t, rtol)
    print(f"  massless fig3 beside it, compiled, 0-{T:g} s: {nb} RHS evaluations, {wb:.3f} s wall")

    model = Model(case)
    p = propagator.Propagator(model, 0.0, y0, rtol, scale, compiled=True)
    k, P = p._k, p._P
    reps = 20000
    k.rhs(0.0, y0, P)
    w = time.perf_counter()
    for _ in range(reps):
        k.rhs(0.0, y0, P)
    wc = (time.perf_counter() - w) / reps
    w = time.perf_counter()
    for _ in range(300):
        model.rhs(0.0, y0)
    wm = (time.perf_counter() - w) / 300
    print(f"\nRHS at N = 4, M = 20 (476 numbers), one call from Python: compiled {wc * 1e6:.2f} µs, numpy "
          f"{wm * 1e6:.0f} µs")

    stiff_comparison("fig3, 1 kg x 20 segments, Case I", case, "case1", 2.0 if q else 10.0, 1e-8,
                     0.5)
    stiff_comparison("1 km steel tether, 20 segments", tether(), "kick", 20.0 if q else 100.0, 1e-8,
                     20.0 if q else 100.0)
    damped = replace(case, damping=np.full(4, 50.0))
    stiff_comparison("fig3, 1 kg x 20 segments, damped (c_i = 50 N s/m), Case I", damped, "case1",
                     0.5 if q else 2.0, 1e-8, 0.5 if q else 2.0)


if __name__ == "__main__":
    main()
