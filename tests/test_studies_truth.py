"""Campbell lines that follow modes, and every eigenvalue accounted for (issue 19)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq, minimize_scalar

from cablestation import equilibrium as eqm
from cablestation import linear, studies
from cablestation.case import Body, Case
from cablestation.caseio import load_case

from conftest import rotated_inertia

CASES = Path(__file__).parent / "cases"


def central_design(seed):
    """A design whose cables all join the two centres of mass: no cable force has a moment, so
    the bodies' rotations leave the translation alone, and r moves as a point mass μ on springs
    Σk in the spin frame. Its axial mode is then exactly ω² = Σk/μ + 3Ω² (the radial epicyclic
    frequency: the Coriolis force of the free tangential motion adds 4Ω², the centrifugal
    softening takes Ω² away), at every spin rate below the centrifugal limit."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 7))
    m1, m2 = 10 ** rng.uniform(3, 6, 2)

    def body(m):
        j1, j2 = rng.uniform(0.3, 1.0, 2)
        j3 = rng.uniform(1.1 * max(j1, j2), 0.95 * (j1 + j2))
        return Body(float(m), rotated_inertia(m * 10 ** rng.uniform(0, 2) * np.array([j1, j2, j3]),
                                              rng.uniform(-0.2, 0.2, 3)))

    l0 = 10 ** rng.uniform(1, 2.5)
    return Case(name=f"central{seed}", body1=body(m1), body2=body(m2), a=np.zeros((n, 3)), b=np.zeros((n, 3)),
                AE=10 ** rng.uniform(4, 7) * rng.uniform(0.5, 1.5, n), l0=np.full(n, l0), Omega=0.1,
                tension_only=bool(rng.integers(2)))


def axial_line(sweep):
    found = [j for j, n in enumerate(sweep.names) if n.startswith("axial stretch")]
    assert len(found) == 1, sweep.names
    return found[0]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_campbell_follows_the_exact_axial_frequency_of_a_generated_family(seed):
    case = central_design(seed)
    k, mu = float(np.sum(case.AE / case.l0)), case.m
    limit = eqm.centrifugal_limit(case)
    assert limit == pytest.approx(np.sqrt(k / mu), rel=1e-9)
    rates = np.linspace(0.05, 0.9, 14) * limit
    sweep = studies.spin_sweep(case, rates)
    assert sweep.no_equilibrium == sweep.solver_failed == ()
    j = axial_line(sweep)
    assert_allclose(sweep.frequencies[:, j], np.sqrt(k / mu + 3 * rates**2), rtol=1e-6)
    # Each body's torque-free precession and the tilt of the orbit plane are at exactly Ω: the
    # degenerate triple is three lines, none taken by the zero eigenvalues (3 null vectors here).
    at_spin = np.isclose(sweep.frequencies, rates[:, None], rtol=1e-7)
    assert np.all(at_spin.sum(axis=1) == 3)
    assert np.all(np.isfinite(sweep.frequencies)) and np.all(sweep.frequencies > 0.1 * rates[:, None])
    assert linear.linearize(dataclasses.replace(case, Omega=rates[0])).modes().rigid_count == 6
    # Reversing the direction of the sweep gives the same lines, row for row.
    down = studies.spin_sweep(case, rates[::-1])
    assert down.names == sweep.names
    assert_allclose(down.frequencies[::-1], sweep.frequencies, rtol=1e-12)


def axis_design():
    """One cable between points on the line of centres: each body hangs from it as a pendulum
    whose stiffness grows with the tension (∝ Ω²), so the pendulum lines rise through the
    axial line. The design is symmetric about the orbit plane: the pitch pendulums (out of the
    plane) are decoupled from the axial stretch and cross it; the yaw pendulums (in the plane)
    couple to it through the sway and the Coriolis force, and avoid it."""
    return Case(name="axis", body1=Body(1e4, np.diag([1.0e4, 2.0e4, 2.6e4])),
                body2=Body(1e4, np.diag([1.5e4, 3.0e4, 4.0e4])), a=np.array([[5.0, 0, 0]]),
                b=np.array([[-4.0, 0, 0]]), AE=np.array([2.5e5]), l0=np.array([50.0]), Omega=0.1)


IN_PLANE, OUT_OF_PLANE = [2, 3, 4, 8], [0, 1, 5, 6, 7]      # (phi3, r1, r2, theta3); the others


def block_frequencies(case, Omega, idx):
    """Oscillatory frequencies of the linear model's block on the coordinates idx [rad/s]."""
    lm = linear.linearize(dataclasses.replace(case, Omega=Omega))
    M, C, K = (X[np.ix_(idx, idx)] for X in (lm.M, lm.C, lm.K))
    n = len(idx)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    return np.sort(lam.imag[lam.imag > 1e-9 * np.abs(lam).max()])


def test_campbell_tells_true_from_avoided_crossings():
    case = axis_design()
    lm = linear.linearize(case)
    for X in (lm.M, lm.C, lm.K):       # the symmetry that decides which crossings are true
        assert np.abs(X[np.ix_(IN_PLANE, OUT_OF_PLANE)]).max() <= 1e-12 * np.abs(X).max()
    sweep = studies.spin_sweep(case, np.linspace(0.02, 0.5, 25))
    j = axial_line(sweep)
    names = sweep.names
    crossed = {names[c.j if c.k == j else c.k].split(" →")[0]: c for c in sweep.crossings if j in (c.j, c.k)}
    avoided = {names[c.j if c.k == j else c.k].split(" →")[0]: c for c in sweep.avoided if j in (c.j, c.k)}
    assert set(crossed) == {"station pitch", "counterweight pitch"}
    assert set(avoided) == {"station yaw", "counterweight yaw"}

    # A true crossing where the out-of-plane pitch frequency meets the in-plane axial one.
    def pitch_minus_axial(Om, which):
        out = block_frequencies(case, Om, OUT_OF_PLANE)
        axial = block_frequencies(case, Om, IN_PLANE)
        pitch = out[np.argmin(np.abs(out - which(Om)))]
        return pitch - axial[np.argmin(np.abs(axial - 1.0))]

    for name, c in crossed.items():
        w0 = sweep.frequencies[np.argmin(np.abs(sweep.spin_rates - c.Omega)), names.index(name)]
        slope = w0 / c.Omega                       # the pendulum lines run nearly through 0
        Om = brentq(pitch_minus_axial, 0.7 * c.Omega, 1.3 * c.Omega, args=(lambda W, s=slope: s * W,), xtol=1e-12)
        assert c.Omega == pytest.approx(Om, rel=1e-6) and c.gap < 1e-6
    # An avoided crossing: the in-plane frequencies stay apart by the gap reported.
    for c in avoided.values():
        def gap(Om, at=c.Omega):
            w = block_frequencies(case, Om, IN_PLANE)
            near = w[np.argsort(np.abs(w - sweep.frequencies[0, j]))[:2]]
            return abs(near[0] - near[1])
        best = minimize_scalar(gap, bounds=(0.9 * c.Omega, 1.1 * c.Omega), method="bounded",
                               options={"xatol": 1e-10})
        assert best.fun > 1e-3
        assert c.gap == pytest.approx(best.fun, rel=0.02) and c.Omega == pytest.approx(best.x, rel=0.02)


def test_a_wide_avoided_crossing_is_followed_along_its_branch_and_named(fig3):
    # fig3's axial stretch meets the in-phase yaw of both bodies near 0.27 rad/s; they repel by
    # ~0.1 rad/s and exchange shapes: each line keeps its frequency branch, and its name says
    # what it turns into.
    sweep = studies.spin_sweep(fig3, np.linspace(0.01, 0.85, 40))
    pair = [c for c in sweep.avoided if c.gap > 0.05]
    assert len(pair) == 1
    c = pair[0]
    assert 0.2 < c.Omega < 0.33
    a, b = sweep.names[c.j], sweep.names[c.k]
    assert {a.split(" → ")[0].split(" + ")[0], b.split(" → ")[0].split(" + ")[0]} >= {"axial stretch"}
    assert "→" in a and "→" in b
    d = sweep.frequencies[:, c.j] - sweep.frequencies[:, c.k]
    assert np.all(np.sign(d) == np.sign(d[0]))       # the two lines do not cross


def heavy_six():
    """Issue 19's 6-cable design with 120000 N min/m = 7.2e6 N s/m of damping per cable."""
    case = load_case(CASES / "six.toml")
    return dataclasses.replace(case, damping=np.full(case.N, 7.2e6))


def test_modes_accounts_for_every_eigenvalue():
    case = heavy_six()
    lm = linear.linearize(case)
    modes = lm.modes()
    lam = np.linalg.eigvals(lm.state_space().state_matrix)
    # 2 per oscillatory mode, 1 per real one, 2 per null vector of K: all 18, each once.
    assert modes.rigid_count == 2 * modes.null_vectors.shape[1] == 2
    assert 2 * len(modes.frequencies) + len(modes.real_eigenvalues) + modes.rigid_count == 18
    listed = np.r_[-modes.damping_rates + 1j * modes.frequencies, -modes.damping_rates - 1j * modes.frequencies,
                   modes.real_eigenvalues, modes.rigid_eigenvalues]
    for x in lam:
        assert np.min(np.abs(listed - x)) <= 1e-9 * np.abs(lam).max()
    # Overdamped: slow real eigenvalues near -0.0044 1/s and fast ones near -2500 1/s.
    assert len(modes.real_eigenvalues) >= 4 and np.all(modes.real_eigenvalues < 0)
    assert np.abs(modes.real_eigenvalues).min() < 0.01 < 1000 < np.abs(modes.real_eigenvalues).max()
    assert_allclose(modes.time_constants, -1 / modes.real_eigenvalues)
    assert np.all((modes.damping_ratios >= -1e-9) & (modes.damping_ratios < 1))
    # An eigenvalue's real shape solves (λ² M + λ C + K) v = 0.
    for x, v in zip(modes.real_eigenvalues, modes.real_shapes.T, strict=True):
        r = (x**2 * lm.M + x * lm.C + lm.K) @ v
        assert np.linalg.norm(r) <= 1e-6 * np.linalg.norm(x**2 * lm.M @ v)
    # The rigid eigenvalues are zero: far nearer 0 than the slowest real one.
    assert np.abs(modes.rigid_eigenvalues).max() < 1e-3 * np.abs(modes.real_eigenvalues).min()


def test_modes_table_lists_overdamped_and_rigid_eigenvalues():
    lm = linear.linearize(heavy_six())
    text = "\n".join(studies.eigenvalue_lines(lm))
    modes = lm.modes()
    assert f"+ {len(modes.real_eigenvalues)} real eigenvalues (overdamped" in text
    assert "time constant [s]" in text and "damping ratio" in text and "decay rate [1/s]" in text
    assert "+ 2 zero eigenvalues, two for each rigid motion: the rigid turn of the whole system about z" in text
    assert len(text.splitlines()) == 1 + len(modes.frequencies) + 2 + len(modes.real_eigenvalues) + 1


def test_sweep_of_a_damped_design_keeps_the_zero_eigenvalues_out():
    case = heavy_six()
    sweep = studies.spin_sweep(case, np.linspace(0.3, 1.5, 7))
    finite = sweep.frequencies[np.isfinite(sweep.frequencies)]
    assert finite.min() > 0.05
    assert np.isfinite(sweep.damping_rates[np.isfinite(sweep.frequencies)]).all()


def test_the_validity_map_runs_on_a_dask_pool_with_the_same_results(fig3, monkeypatch):
    # issue 18: validity on the same pool as sweeps; a real LocalCluster, the runs spread over
    # its worker processes, which import this checkout
    pytest.importorskip("distributed")
    from cablestation.sweep import driver

    root = str(Path(__file__).resolve().parent.parent)
    monkeypatch.setenv("PYTHONPATH", root)
    kw = dict(t_end=20.0, dt=0.5, scales=(0.3, 3.0), fractions=(-0.3, 0.3), marks=("case1",))
    serial = studies.validity_map(fig3, "case1", **kw)
    with driver.pool(workers=2) as pool_map:
        pooled = studies.validity_map(fig3, "case1", map=pool_map, **kw)
    for name in ("angular_amplitude", "angular_error", "radial_distance_error", "radial_angle_error"):
        assert np.array_equal(getattr(serial, name), getattr(pooled, name)), name
    assert serial.marks == pooled.marks and serial.marks["case1"][1] > 0
