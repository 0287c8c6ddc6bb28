"""The compiled path against the numpy path: the numba RHS against nonlinear.Model, whole runs,
inputs, save/restore, failures, and numba's cache across processes."""

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import replace

import numpy as np
import pytest

from cablestation import SimulationError, coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.core import kernel
from cablestation.nonlinear import Model

from conftest import general_case

numba = pytest.importorskip("numba", reason="the compiled path needs numba (pip install 'cablestation[fast]')")


def start(case, scenario="case1"):
    e = eqm.solve(case)
    q0, qdot0 = responses.initial_q(e, case.scenario(scenario))
    y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
    return e, y0, propagator.tolerance_scale(case, e, y0)


def ring_case(base, n, damping, tension_only):
    """fig3's bodies with n cables round a ring of radius 3 m with staggered lengths."""
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.1
    ring = 3.0 * np.column_stack([np.zeros(n), np.cos(ang), np.sin(ang)])
    return replace(base, name=f"ring{n}", a=ring + [base.a[0, 0], 0, 0], b=ring + [base.b[0, 0], 0, 0],
                   AE=np.full(n, base.AE[0] * 4 / n) * np.linspace(0.8, 1.2, n),
                   l0=np.full(n, base.l0[0]) * (1 + 1e-3 * np.sin(3 * ang)), damping=np.full(n, damping),
                   tension_only=tension_only, scenarios={})


def both(case, t0, y0, rtol, scale):
    return (propagator.Propagator(Model(case), t0, y0, rtol, scale, compiled=False),
            propagator.Propagator(Model(case), t0, y0, rtol, scale, compiled=True))


def close(a, b, rel):
    """|a - b| within rel of each component's largest size over the run."""
    size = np.maximum(np.abs(a).max(axis=0), np.abs(b).max(axis=0))
    return float((np.abs(a - b) / size).max()) <= rel


@pytest.mark.parametrize("winches", [False, True])
@pytest.mark.parametrize("which", ["fig3", "general-slack", "ring12-damped-slack", "ring40-damped"])
def test_numba_rhs_equals_the_model(fig3, which, winches):
    # A second statement of eqs 1-15: equal to Model.rhs over generated states, taut and slack,
    # with and without winches paying out (or in) and a cut cable.
    case = {"fig3": fig3, "general-slack": general_case(tension_only=True),
            "ring12-damped-slack": ring_case(fig3, 12, 50.0, True),
            "ring40-damped": ring_case(fig3, 40, 80.0, False)}[which]
    k = propagator.compiled_kernel(Model(case), True)
    e = eqm.solve(case)
    rng = np.random.default_rng(7)
    model = Model(case)
    t = 0.0
    if winches:
        t = 7.5
        alive = np.ones(case.N, bool)
        alive[1] = False
        model.set_cables(3.0, case.l0 * (1 + 0.01 * rng.normal(size=case.N)), 0.05 * rng.normal(size=case.N), alive)
    P = kernel.params(model.Omega, model.m, model.tension_only, model.damped, model.I1, model.I2,
                      [[1.0, -2.0, 3.0], [0.5, 0.0, -4.0]], model.a, model.b, model.AE, model.l0, model.c,
                      model.l0dot, model.alive, model.t_ref)
    model.set_torques([1.0, -2.0, 3.0], [0.5, 0.0, -4.0])
    slack = 0
    for _ in range(50):
        q, qdot = rng.normal(size=9) * 0.05, rng.normal(size=9) * 0.01
        q[3:6] = rng.normal(size=3) * 0.5            # up to ~1 m off: some cables slack
        y = coords.state_from_q(e, case.Omega, q, qdot)
        ref = model.rhs(t, y)
        got = k.rhs(t, y, P)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        if case.N <= 12:                              # the scalar RHS: the same operations
            np.testing.assert_array_equal(got, ref)
        g = k.gaps(t, y, P)
        l0 = model.cables_at(t).l0
        gap = np.where(model.alive, model.cable_forces(y, t=t)[2] - l0, 1.0)
        np.testing.assert_allclose(g, gap, rtol=0, atol=1e-12 * model.l0.max())
        slack += np.sum(g < 0)
    assert slack > 0 or not case.tension_only


def test_paths_agree_on_case1(fig3):
    e, y0, scale = start(fig3)
    t = responses.time_grid(300.0, 0.5)
    a, b = both(fig3, 0.0, y0, 1e-10, scale)
    Ya, Yb = a.run(t), b.run(t)
    assert b.compiled and not a.compiled
    assert a.nfev == b.nfev                  # the same steps
    # The same operations in the same order on both paths: equal to the last bit (the issue
    # asks for 1e-12 relative).
    np.testing.assert_array_equal(Ya, Yb)


def test_paths_agree_across_slack_kinks(fig3):
    e, y0, scale = start(fig3, "case2")
    t = responses.time_grid(30.0, 0.1)
    a, b = both(fig3, 0.0, y0, 1e-10, scale)
    Ya, Yb = a.run(t), b.run(t)
    assert a.events == b.events > 5
    assert a.nfev == b.nfev
    assert close(Ya, Yb, 1e-12)


def test_paths_agree_on_a_damped_case_with_many_slack_cables(fig3):
    case = ring_case(fig3, 12, 40.0, True)
    e = eqm.solve(case)
    y0 = coords.state_from_q(e, case.Omega, np.r_[0.01, -0.02, 0.01, -2.0, 1.0, 0.5, 0.0, 0.01, 0.0], np.full(9, 1e-3))
    scale = propagator.tolerance_scale(case, e, y0)
    a, b = both(case, 0.0, y0, 1e-9, scale)
    t = np.linspace(0.0, 40.0, 81)
    Ya, Yb = a.run(t), b.run(t)
    assert a.events == b.events > 50
    assert a.nfev == b.nfev
    assert close(Ya, Yb, 1e-12)


def test_paths_agree_with_a_torque_history_and_save_restore(fig3):
    e, y0, scale = start(fig3, "case2")
    t = responses.time_grid(20.0, 0.1)
    u = np.column_stack([20 * np.sin(t / 3), np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t)),
                         -10 * np.cos(t / 2), np.zeros(len(t))])
    out = []
    for p in both(fig3, 0.0, y0, 1e-10, scale):
        Y = [y0]
        for k in range(1, len(t)):
            p.set_input(u[k - 1, :3], u[k - 1, 3:])
            Y.append(p.advance(t[k]))
            if k == 100:
                saved = json.loads(json.dumps(p.save()))
        first = np.array(Y)
        p.restore(saved)
        again = [p.advance(tk) for tk in t[101:]]     # torques held at u[99] from t = 10 s
        out.append((first, np.array(again), p.nfev, p.events))
    (fa, ra, na, ea), (fb, rb, nb, eb) = out
    assert close(fa, fb, 1e-12) and close(ra, rb, 1e-12)
    assert na == nb and ea == eb


def test_a_failed_compiled_advance_leaves_the_last_good_point(fig3):
    # A torque of 1e300 N m makes the state non-finite: the step fails on both paths, and the
    # current point stays where it was.
    e, y0, scale = start(fig3)
    for p in both(fig3, 0.0, y0, 1e-10, scale):
        y1 = p.advance(1.0)
        p.set_input([1e300, 0, 0], [0, 0, 0])
        with pytest.raises(SimulationError, match="integration failed at t = 1 s"):
            p.advance(2.0)
        assert p.t == 1.0
        np.testing.assert_array_equal(p.y, y1)
        p.set_input([0, 0, 0], [0, 0, 0])
        assert np.all(np.isfinite(p.advance(2.0)))


def test_environment_variable_forces_the_numpy_path(fig3, monkeypatch):
    e, y0, scale = start(fig3)
    monkeypatch.setenv("CABLESTATION_NUMBA", "0")
    assert not propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale).compiled
    monkeypatch.delenv("CABLESTATION_NUMBA")
    assert propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale).compiled


def test_the_loop_runs_compiled_ahead_of_time_where_a_c_compiler_is(fig3):
    # With numba and a C compiler the propagator runs the ahead-of-time module (a build that
    # fails, e.g. SAMPLE_SIGNATURE no longer matching kernel.sample, would leave the slower
    # start of numba's cache, recorded in "failed"), with the numpy path's results.
    import shutil

    from cablestation import compiled
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the ahead-of-time module cannot be built here (numba's cache serves)")
    sample = compiled.sampler()
    failed = compiled.aot_path().parent / "failed"
    assert not failed.is_file(), failed.read_text()
    assert compiled.aot_path().is_file() and sample is not compiled.kernel().sample
    assert type(sample).__module__ != "numba.core.registry" and "Dispatcher" not in type(sample).__name__
    e, y0, scale = start(fig3, "case2")
    t = responses.time_grid(20.0, 0.1)
    a, b = both(fig3, 0.0, y0, 1e-10, scale)
    np.testing.assert_array_equal(a.run(t), b.run(t))
    assert propagator.compiled_sampler(Model(fig3)) is sample and a.nfev == b.nfev


def test_without_the_ahead_of_time_module_numbas_cache_serves(fig3, tmp_path, monkeypatch):
    # Where the ahead-of-time module cannot be built (recorded in "failed"), the propagator runs
    # numba's compiled kernel.sample, with the same steps and results.
    from cablestation import compiled
    e, y0, scale = start(fig3, "case2")
    t = responses.time_grid(20.0, 0.1)
    aot = compiled.sampler()
    fake = tmp_path / "aot-x" / "cablestation_aot_x.so"
    fake.parent.mkdir()
    (fake.parent / "failed").write_text("CompileError: no C compiler\n")
    monkeypatch.setattr(compiled, "aot_path", lambda: fake)
    monkeypatch.setattr(compiled, "_SAMPLER", None)
    jit = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale, compiled=True)
    assert compiled.sampler() is compiled.kernel().sample is not aot      # numba's dispatcher
    monkeypatch.setattr(compiled, "_SAMPLER", aot)
    ahead = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale, compiled=True)
    np.testing.assert_array_equal(jit.run(t), ahead.run(t))
    assert jit.nfev == ahead.nfev and jit.events == ahead.events > 2


@pytest.mark.slow
def test_compiled_once_per_machine_across_processes_and_copies(tmp_path):
    # Fresh processes, each importing the core from its own fresh copy (as an FMU extracts it
    # into a new temporary folder): the first compiles the kernel and builds the ahead-of-time
    # module, the second imports that module without importing numba. With the module marked as
    # failed to build, a third compiles kernel.sample with numba and a fourth loads numba's cache.
    import cablestation

    script = textwrap.dedent("""
        import importlib, json, shutil, sys, pathlib
        src, dst = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
        shutil.copytree(src, dst / "core_copy")
        sys.path.insert(0, str(dst))
        core = importlib.import_module("core_copy")
        from core_copy import compiled, propagator, caseio, equilibrium, coords, responses, nonlinear
        case = caseio.load_case("fig3")
        e = equilibrium.solve(case)
        y0 = coords.state_from_q(e, case.Omega, *responses.initial_q(e, case.scenario("case1")))
        p = propagator.Propagator(nonlinear.Model(case), 0.0, y0, 1e-10, propagator.tolerance_scale(case, e, y0))
        y = p.advance(10.0)
        out = {"compiled": p.compiled, "numba": "numba" in sys.modules, "y": y.tolist(),
               "aot": str(compiled.aot_path()), "built": compiled.aot_path().is_file()}
        if out["numba"]:
            k = compiled.kernel()
            out.update(hits=sum(k.sample.stats.cache_hits.values()), misses=sum(k.sample.stats.cache_misses.values()))
        print(json.dumps(out))
    """)
    env = {**os.environ, "CABLESTATION_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("CABLESTATION_NUMBA", None)
    runs = []
    for i in range(4):
        if i == 2:
            aot = runs[0]["aot"]
            os.remove(aot)
            with open(os.path.join(os.path.dirname(aot), "failed"), "w") as f:
                f.write("marked by the test\n")
        (tmp_path / f"run{i}").mkdir()
        r = subprocess.run([sys.executable, "-c", script, os.path.dirname(cablestation.__file__),
                            str(tmp_path / f"run{i}")], env=env, capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr
        runs.append(json.loads(r.stdout.strip().splitlines()[-1]))
    assert all(r["compiled"] for r in runs) and len({r["aot"] for r in runs}) == 1
    assert runs[0]["aot"].startswith(str(tmp_path / "cache"))
    assert runs[0]["built"] and runs[0]["numba"]                      # built in the first process
    assert runs[1]["built"] and not runs[1]["numba"]                  # imported in the second, without numba
    assert runs[2]["misses"] == 1 and runs[2]["hits"] == 0            # numba compiles sample in the third
    assert runs[3]["misses"] == 0 and runs[3]["hits"] == 1            # and loads its cache in the fourth
    assert runs[0]["y"] == runs[1]["y"] == runs[2]["y"] == runs[3]["y"]


# ---------------------------------------------------------------- the FMU's outputs and C-callable step
def states_around(case, e, rng, n=30):
    """States about equilibrium, up to ~1 m off (some cables slack), with rates."""
    for _ in range(n):
        q, qdot = rng.normal(size=9) * 0.05, rng.normal(size=9) * 0.01
        q[3:6] = rng.normal(size=3) * 0.5
        yield coords.state_from_q(e, case.Omega, q, qdot)


@pytest.mark.parametrize("which", ["fig3", "general-slack", "ring12-damped-slack", "ring40-damped", "designs"])
def test_state_outputs_equal_the_librarys_outputs(fig3, which):
    # kernel.state_outputs (the FMU's outputs, one state at a time) against
    # responses.nonlinear_outputs (the library's, vectorised), on both paths.
    from design_corpus import corpus
    cases = {"fig3": [fig3], "general-slack": [general_case(tension_only=True)],
             "ring12-damped-slack": [ring_case(fig3, 12, 50.0, True)],
             "ring40-damped": [ring_case(fig3, 40, 80.0, False)], "designs": corpus(6, seed=11)}[which]
    rng = np.random.default_rng(3)
    slack = 0
    for case in cases:
        e = eqm.solve(case)
        model = Model(case)
        E = kernel.equilibrium_params(e.A, e.B, e.R)
        Y = np.array(list(states_around(case, e, rng)))
        r = responses.nonlinear_outputs(model, e, np.zeros(len(Y)), Y, invariants=False)
        want = np.column_stack([r.q, r.qdot, r.separation, r.omega1, r.omega2, r.tensions])
        scale = np.abs(want).max(axis=0) + 1e-300
        for compiled in (False, True):
            p = propagator.Propagator(model, 0.0, Y[0], 1e-10, np.ones(20), compiled=compiled)
            got = np.empty_like(want)
            for i, y in enumerate(Y):
                p.restart(0.0, y)
                p.state_outputs(E, got[i])
            assert p.compiled == compiled
            np.testing.assert_array_less(np.abs(got - want) / scale, 1e-12)
        slack += np.sum(r.tensions == 0.0)
    assert slack > 0 or not cases[0].tension_only


def native_stepper(p, E, out):
    """p's C-callable advance (Propagator.native_advance), called through ctypes: t -> code."""
    import ctypes
    na = p.native_advance(E, out)
    f = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double)(na.address)
    arrays, scalars = na.arrays.ctypes.data, na.scalars.ctypes.data
    return lambda t1: f(arrays, scalars, t1), na


@pytest.mark.parametrize("which", ["case1", "case2-kinks", "ring12-damped-slack"])
def test_the_native_advance_is_advance_bit_for_bit(fig3, which):
    # The FMU's step without Python against Propagator.advance: the same states to the bit,
    # across kinks, an input change and a save/restore, and the outputs of state_outputs.
    from cablestation import compiled
    case = ring_case(fig3, 12, 50.0, True) if which.startswith("ring") else fig3
    if which.startswith("ring"):
        e = eqm.solve(case)
        y0 = coords.state_from_q(e, case.Omega, np.r_[0.01, -0.02, 0.01, -2.0, 1.0, 0.5, 0.0, 0.01, 0.0],
                                 np.full(9, 1e-3))
        scale = propagator.tolerance_scale(case, e, y0)
    else:
        e, y0, scale = start(case, which[:5])
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    a = propagator.Propagator(Model(case), 0.0, y0, 1e-10, scale, compiled=True)
    b = propagator.Propagator(Model(case), 0.0, y0, 1e-10, scale, compiled=True)
    out_b, want = np.zeros(kernel.OUT_TENSION + case.N), np.zeros(kernel.OUT_TENSION + case.N)
    step, keep = native_stepper(b, E, out_b)
    t = np.round(np.arange(1, 4001) * 5e-3, 12)           # 20 s at 5 ms
    for k, tk in enumerate(t):
        if k == 1000:
            for p in (a, b):
                p.set_input([30.0, 0.0, -5.0], [0.0, 10.0, 0.0])
        if k == 2000:
            saved = a.save()
            b.restore(json.loads(json.dumps(b.save())))
            a.restore(saved)
        assert step(tk) == compiled.DONE
        ya = a.advance(tk)
        assert b.t == tk and np.array_equal(b.y, ya), (k, tk)
        if k % 97 == 0:
            np.testing.assert_array_equal(out_b, a.state_outputs(E, want))
    assert a.nfev == b.nfev and a.events == b.events
    assert a.events > (5 if which != "case1" else -1)           # kinks crossed inside the C function


def test_a_failed_native_advance_leaves_the_last_good_point(fig3):
    # As test_a_failed_compiled_advance_leaves_the_last_good_point, through the C function:
    # it returns FAILED + the kernel's status and leaves t, y and the outputs alone;
    # Propagator.failure then gives advance()'s error.
    from cablestation import compiled
    e, y0, scale = start(fig3)
    E = kernel.equilibrium_params(e.A, e.B, e.R)
    p = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, scale, compiled=True)
    out = np.zeros(kernel.OUT_TENSION + fig3.N)
    step, keep = native_stepper(p, E, out)
    assert step(1.0) == compiled.DONE
    y1, out1 = p.y.copy(), out.copy()
    p.set_input([1e300, 0, 0], [0, 0, 0])
    code = step(2.0)
    assert code >= compiled.FAILED and code - compiled.FAILED in (kernel.FAIL_STEP, kernel.FAIL_NONFINITE)
    assert p.t == 1.0 and np.array_equal(p.y, y1) and np.array_equal(out, out1)
    with pytest.raises(SimulationError, match="integration failed at t = 1 s"):
        raise p.failure(code - compiled.FAILED)
    p.set_input([0, 0, 0], [0, 0, 0])
    assert step(2.0) == compiled.DONE and p.t == 2.0 and np.all(np.isfinite(p.y))
