"""Model Exchange: the native FMU integrated by the host's solver (fmpy's CVode, OMSimulator's
CVODE, fmuCheck's forward Euler), slack kinks found as state events, against the same FMU's
Co-Simulation and the library."""

import hosts
import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytestmark = pytest.mark.fmu

TOL = 1e-10


@pytest.fixture(scope="session")
def me_fmu(tmp_path_factory):
    from cablestation.fmu import build, native
    if native.missing():
        pytest.skip(f"the native FMU cannot be built here: {native.missing()}")
    return build("fig3", tmp_path_factory.mktemp("me") / "CableStation.fmu", scenario="case1")


def scenario_start(fig3, scenario):
    from cablestation.fmu import case_data
    data = case_data(fig3, scenario)
    return ({f"dq0[{i + 1}]": v for i, v in enumerate(data["dq0"])}
            | {f"dqdot0[{i + 1}]": v for i, v in enumerate(data["dqdot0"])})


def me_run(path, stop, outputs, start=None, calls=None, tol=TOL, **kw):
    logger = (lambda *args: calls.append(args[0])) if calls is not None else None
    return fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=tol,
                             stop_time=stop, output_interval=0.1, output=outputs, start_values=start or {},
                             fmi_call_logger=logger, **kw)


def cs_run(path, stop, outputs, start=None, **kw):
    return fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=stop, step_size=0.1,
                             output_interval=0.1, output=outputs, start_values=start or {},
                             relative_tolerance=TOL, **kw)


def kinks(fig3, scenario, t_end):
    """The slack kinks the library's integrator crosses on a scenario (Propagator.events)."""
    from cablestation import Station, coords, propagator
    from cablestation.nonlinear import Model

    st = Station(fig3)
    q0, qdot0 = st.initial_conditions(scenario)
    y0 = coords.state_from_q(st.equilibrium, fig3.Omega, q0, qdot0)
    prop = propagator.Propagator(Model(fig3), 0.0, y0, TOL, propagator.tolerance_scale(fig3, st.equilibrium, y0))
    prop.advance(t_end)
    return prop.events


# CVode's own error decides the tolerance: on Case II (cables going slack, the tilt pumped from
# 0.2 to 6 degrees) its BDF at rtol 1e-10 ends 1.4e-5 m from the library at rtol 1e-12 (whose
# own error is 1.4e-8 m, the co-simulation's too), at 1e-11 2.0e-6 m, at 1e-12 1.3e-7 m.
@pytest.mark.parametrize("scenario, tol", [("case1", 1e-10), ("case2", 1e-12)])
def test_cvode_follows_the_co_simulation_to_a_micrometre(me_fmu, fig3, scenario, tol):
    start = scenario_start(fig3, scenario)
    calls = []
    me = me_run(me_fmu, 300.0, ["separation", "q[1]"], start, calls=calls, tol=tol)
    cs = cs_run(me_fmu, 300.0, ["separation", "q[1]"], start)
    assert me["time"][-1] == pytest.approx(300.0)
    # fmpy also records each event's time (twice: before and after it); compare on the grid
    on_grid = [np.flatnonzero(np.abs(me["time"] - t) < 1e-9)[-1] for t in cs["time"]]
    assert np.abs(me["separation"][on_grid] - cs["separation"]).max() <= 1e-6
    if scenario == "case2":
        # every slack kink the library crosses is a state event of the host's solver
        events = sum(1 for c in calls if c.startswith("fmi2EnterEventMode"))
        expected = kinks(fig3, scenario, 300.0)
        assert expected > 10 and events == expected, (events, expected)


def test_energy_and_angular_momentum_hold_to_the_solvers_tolerance(me_fmu, fig3):
    start = scenario_start(fig3, "case1") | {f"cable[{k + 1}].damping": 0.0 for k in range(fig3.N)}
    r = me_run(me_fmu, 300.0, ["energy", "H[1]", "H[2]", "H[3]"], start)
    E = r["energy"]
    H = np.column_stack([r["H[1]"], r["H[2]"], r["H[3]"]])
    assert np.abs(E - E[0]).max() <= 1e-7 * abs(E[0]), np.abs(E - E[0]).max() / abs(E[0])
    assert np.abs(H - H[0]).max() <= 1e-7 * np.abs(H[0]).max()


def test_a_cut_set_by_the_host_takes_effect_at_the_next_event(me_fmu, fig3):
    from cablestation import Station

    start = scenario_start(fig3, "case1")
    signals = np.array([(0.0, False), (10.0, False), (10.0, True), (40.0, True)],
                       dtype=[("time", np.float64), ("cable[1].cut", np.bool_)])
    me = me_run(me_fmu, 40.0, ["separation", "tension[1]", "tension[2]"], start, input=signals)
    r = Station(fig3).simulate("cut1", t=np.linspace(0.0, 40.0, 401))
    assert (me["tension[1]"][me["time"] > 10.0 + 1e-9] == 0.0).all()
    assert (me["tension[1]"][me["time"] < 10.0 - 1e-9] > 0.0).all()
    assert np.abs(np.interp(r.t, me["time"], me["separation"]) - r.separation).max() <= 1e-5


def test_fmucheck_runs_model_exchange(me_fmu, tmp_path):
    if not hosts.FMUCHECK.is_file():
        pytest.skip(f"fmuCheck is not at {hosts.FMUCHECK}")
    proc, log, out = hosts.fmucheck(me_fmu, tmp_path, stop=30.0, step=1e-3, kind="me", log_level=3)
    assert proc.returncode == 0, f"{hosts.describe(proc)}\n{log[-3000:]}"
    assert "0 warning(s) and error(s)" in log and "\t0 Error(s)" in log, log[-3000:]
    assert hosts.read_csv(out)["time"][-1] == pytest.approx(30.0)


def test_omsimulator_integrates_model_exchange_with_cvode(me_fmu, fig3, tmp_path):
    exe = hosts.unpack_omsimulator(tmp_path / "oms")
    if exe is None:
        pytest.skip(f"OMSimulator's archive is not at {hosts.OMS_ARCHIVE}")
    proc = hosts.omsimulator(exe, [me_fmu, "--mode=me", "--solver=cvode", "--stopTime=60", "--stepSize=0.1",
                                   f"--tolerance={TOL}", "--resultFile=out.mat"], tmp_path)
    assert proc.returncode == 0, hosts.describe(proc)
    assert "error" not in (proc.stdout + proc.stderr).lower(), hosts.describe(proc)
    cols = hosts.read_oms_mat(tmp_path / "out.mat")
    ref = me_run(me_fmu, 60.0, ["separation"])
    assert cols["time"][-1] == pytest.approx(60.0)
    assert np.abs(np.interp(ref["time"], cols["time"], cols["separation"]) - ref["separation"]).max() <= 1e-6


def test_states_saved_in_continuous_time_are_restored_bit_for_bit(me_fmu):
    from ctypes import c_double

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    md = read_model_description(str(me_fmu))
    unzipdir = extract(str(me_fmu))
    fmu = FMU2Model(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.modelExchange.modelIdentifier,
                    instanceName="me")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    n = md.numberOfContinuousStates
    assert n == 20
    xs, dx, t = (c_double * n)(), (c_double * n)(), [0.0]

    def euler(steps, h=1e-3):
        """Forward Euler by hand, as any host uses the states and their derivatives."""
        for _ in range(steps):
            fmu.getContinuousStates(xs, n)
            fmu.getDerivatives(dx, n)
            t[0] += h
            fmu.setTime(t[0])
            fmu.setContinuousStates((c_double * n)(*[xs[i] + h * dx[i] for i in range(n)]), n)
            fmu.completedIntegratorStep()
        fmu.getContinuousStates(xs, n)
        return list(xs)

    start = euler(100)
    state, t_saved = fmu.getFMUstate(), t[0]
    first = euler(200)
    fmu.setFMUstate(state)                   # the state carries the time
    t[0] = t_saved
    second = euler(200)
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()
    assert first == second and first != start
