"""The CableStation FMU (the native engine, the default build), built once per session, driven by
fmpy in fresh processes (tests/fmu_runner.py), each of which must exit normally; and what only
the Python-slave fallback has."""

import importlib
import json
import subprocess
import sys
import venv
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from cablestation import equilibrium as eqm
from cablestation import fmu, linear, responses

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
pytestmark = pytest.mark.fmu

RUNNER = Path(__file__).with_name("fmu_runner.py")
Q_OUT = [f"q[{i}]" for i in range(1, 10)]


@pytest.fixture(scope="session")
def fmu_path(tmp_path_factory):
    from cablestation.fmu import build, engine, native
    if native.missing():
        pytest.skip(f"the native FMU cannot be built here: {native.missing()}")
    path = build("fig3", tmp_path_factory.mktemp("fmu") / "CableStation.fmu")
    assert engine(path) == "native"
    return path


@pytest.fixture(scope="session")
def python_fmu(tmp_path_factory):
    from cablestation.fmu import build, engine
    path = build("fig3", tmp_path_factory.mktemp("pyfmu") / "CableStation.fmu", engine="python")
    assert engine(path) == "python"
    return path


def run(scenario, path, args=None, python=sys.executable, cwd=None):
    proc = subprocess.run([python, str(RUNNER), scenario, str(path), json.dumps(args or {})],
                          capture_output=True, text=True, timeout=900, cwd=cwd)
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    assert lines, f"runner produced no result (exit {proc.returncode}):\n{proc.stdout}\n{proc.stderr}"
    # The process ends normally, the interpreter's own clean-up included.
    assert proc.returncode == 0, f"runner exit {proc.returncode}:\n{proc.stderr}"
    return json.loads(lines[-1][len("RESULT "):])


def simulate_fmu(path, stop_time, outputs, start_values=None, step=0.1, python=sys.executable, cwd=None, **extra):
    out = run("simulate", path, dict(stop_time=stop_time, step=step, outputs=outputs,
                                     start_values=start_values or {}, **extra), python=python, cwd=cwd)
    cols = {k: np.array(v) for k, v in out["columns"].items()}
    # fmpy ends a run quietly when a step is discarded: the end time tells.
    assert cols["time"][-1] == pytest.approx(stop_time, abs=1e-9), out["log"]
    return cols, out["log"]


@pytest.fixture(scope="session")
def fig3_model(fig3):
    e = eqm.solve(fig3)
    return e, linear.linearize(fig3, e)


def exact_linear(M, C, K, x0, t, B=None, u=None, t_on=0.0):
    """x(t) of M q'' + C q' + K q = B u (u switched on at t_on) by eigen-decomposition: an
    independent route from the FMU's matrix-exponential stepping."""
    A = np.block([[np.zeros((9, 9)), np.eye(9)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam, V = np.linalg.eig(A)
    Vinv = np.linalg.inv(V)
    X = np.real(np.array([V @ (np.exp(lam * tk) * (Vinv @ x0)) for tk in t]))
    if u is not None:
        # Constant forcing from t_on: integral of exp(A s) ds b via the augmented exponential.
        b = np.r_[np.zeros(9), np.linalg.solve(M, B @ u)]
        big = np.zeros((19, 19))
        big[:18, :18], big[:18, 18] = A, b
        for k, tk in enumerate(t):
            if tk > t_on:
                X[k] += expm(big * (tk - t_on))[:18, 18]
    return X


def test_fmu_passes_fmpy_validation(fmu_path):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(fmu_path)) == []


def test_model_description_is_complete(fmu_path, fig3):
    root = ET.fromstring(zipfile.ZipFile(fmu_path).read("modelDescription.xml"))
    de = root.find("DefaultExperiment")
    assert (float(de.get("startTime")), float(de.get("stopTime")), float(de.get("stepSize"))) == (0, 300, 0.1)
    assert root.find("LogCategories") is not None
    variables = {sv.get("name"): sv for sv in root.find("ModelVariables")}
    for sv in variables.values():
        assert sv.get("description"), sv.get("name")
        real = sv.find("Real")
        if real is not None:
            assert real.get("unit"), sv.get("name")
    for name in ["spin_rate", "body1.mass", "body2.inertia[3,3]", f"cable[{fig3.N}].l0", "tension_only", "linear",
                 "dq0[9]", "dqdot0[9]", "rtol"]:
        assert variables[name].get("causality") == "parameter"
        assert variables[name].get("variability") == "fixed"
    for name in ["eq.phi[1]", "eq.R[1]", "eq.separation", f"eq.tension[{fig3.N}]", "M[9,9]", "C[4,5]", "K[1,1]"]:
        assert variables[name].get("causality") == "calculatedParameter"
    assert f"tension[{fig3.N + 1}]" not in variables
    assert variables["T1[1]"].get("causality") == "input"
    assert variables["H[3]"].get("causality") == "output"
    assert float(variables["spin_rate"].find("Real").get("start")) == pytest.approx(fig3.Omega, rel=1e-15)
    # Every output, calculated parameter, state and derivative is an initial unknown (FMI 2.0,
    # 2.2.8), and the states' derivatives are Model Exchange's.
    idx = {int(u.get("index")) for u in root.find("ModelStructure/InitialUnknowns")}
    names = list(variables)
    expected = {i + 1 for i, n in enumerate(names)
                if variables[n].get("causality") in ("output", "calculatedParameter", "local")}
    assert idx == expected
    ders = [int(u.get("index")) for u in root.find("ModelStructure/Derivatives")]
    assert len(ders) == 20 and all(names[i - 1].startswith("der(state.") for i in ders)
    assert root.find("ModelExchange") is not None and root.find("CoSimulation") is not None
    assert root.get("modelName") == "fig3" and int(root.get("numberOfEventIndicators")) == fig3.N


def test_fmu_matches_library_nonlinear_simulation(fmu_path, fig3, fig3_model):
    e, _ = fig3_model
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    t = responses.time_grid(300.0, 0.1)
    lib = responses.simulate_nonlinear(fig3, e, q0, qdot0, t, rtol=1e-10)
    cols, _ = simulate_fmu(fmu_path, 300.0, Q_OUT + ["separation", "tension[1]", "omega1[3]", "energy", "H[3]"])
    assert np.allclose(cols["time"], t, atol=1e-9)
    # Issue requirement: 1e-6 relative at every communication point, relative to each signal's size.
    pairs = [(cols[f"q[{i + 1}]"], lib.q[:, i]) for i in range(9)] + [
        (cols["separation"], lib.separation), (cols["tension[1]"], lib.tensions[:, 0]),
        (cols["omega1[3]"], lib.omega1[:, 2]), (cols["energy"], lib.energy), (cols["H[3]"], lib.H[:, 2])]
    for got, ref in pairs:
        assert np.abs(got - ref).max() <= 1e-6 * np.abs(ref).max()


def test_small_perturbation_follows_the_fmus_own_linear_model(fmu_path, fig3, fig3_model):
    e, _ = fig3_model
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    names = [f"{m}[{i},{j}]" for m in "MCK" for i in range(1, 10) for j in range(1, 10)]
    errors = {}
    for scale in (1.0, 0.1):
        start = {f"dq0[{i + 1}]": scale * q0[i] for i in range(9)}
        start.update({f"dqdot0[{i + 1}]": scale * qdot0[i] for i in range(9)})
        cols, _ = simulate_fmu(fmu_path, 300.0, Q_OUT + names + ["separation", "eq.R[1]", "eq.R[2]", "eq.R[3]"],
                               start)
        M, C, K = (np.array([cols[f"{m}[{i},{j}]"][0] for i in range(1, 10) for j in range(1, 10)]).reshape(9, 9)
                   for m in "MCK")
        X = exact_linear(M, C, K, scale * np.r_[q0, qdot0], cols["time"])
        # The paper's quantities: body angles about x and y, and the distance between the
        # centres (to first order in the linear model, see responses.paper_quantities).
        Re = np.array([cols[f"eq.R[{i}]"][0] for i in (1, 2, 3)]) if "eq.R[1]" in cols else np.asarray(e.R)
        e_hat = Re / np.linalg.norm(Re)
        pairs = [(X[:, i], cols[f"q[{i + 1}]"]) for i in (0, 1, 6, 7)]
        pairs.append((X[:, 3:6] @ e_hat, cols["separation"] - np.linalg.norm(Re)))
        errors[scale] = max(np.abs(lin - nl).max() / np.abs(lin).max() for lin, nl in pairs)
    # The neglected terms are second order in the amplitude, so the linear model's relative
    # error shrinks in proportion to it: Case I gives about 0.2 (the 300 s phase drift of the
    # angles); a tenth of Case I must give about a tenth of that.
    assert errors[0.1] < 0.15 * errors[1.0]
    assert errors[0.1] < 0.03


def test_linear_mode_matches_exact_solution(fmu_path, fig3, fig3_model):
    e, lm = fig3_model
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    start = {"linear": True} | {f"dq0[{i + 1}]": q0[i] for i in range(9)}
    start.update({f"dqdot0[{i + 1}]": qdot0[i] for i in range(9)})
    cols, _ = simulate_fmu(fmu_path, 300.0, Q_OUT, start)
    X = exact_linear(lm.M, lm.C, lm.K, np.r_[q0, qdot0], cols["time"])
    for i in range(9):
        # 1e-8 of each signal's size, with a floor for the coordinates this symmetric case leaves
        # at round-off level.
        assert np.abs(cols[f"q[{i + 1}]"] - X[:, i]).max() <= 1e-8 * np.abs(X[:, i]).max() + 1e-14


def test_torque_step_follows_the_linear_model_with_its_input_matrix(fmu_path, fig3_model):
    e, lm = fig3_model
    tau, t_on = 20.0, 10.0                   # N m about body 1's x axis, from t = 10 s
    inp = [[0.0, 0.0], [t_on, 0.0], [t_on, tau], [200.0, tau]]
    start = {f"dq0[{i + 1}]": 0.0 for i in range(9)} | {f"dqdot0[{i + 1}]": 0.0 for i in range(9)}
    cols, _ = simulate_fmu(fmu_path, 200.0, Q_OUT, start, input=inp, input_names=["T1[1]"])
    X = exact_linear(lm.M, lm.C, lm.K, np.zeros(18), cols["time"], B=lm.B_u, u=np.r_[tau, 0, 0, 0, 0, 0],
                     t_on=t_on)
    amp = np.abs(X[:, 0]).max()
    assert amp > 1e-4                        # a real response: ~0.01 deg and more
    for i in (0, 1, 6, 7):
        assert np.abs(cols[f"q[{i + 1}]"] - X[:, i]).max() <= 0.01 * np.abs(X[:, i]).max()


def test_get_set_state_reproduces_a_run_bit_for_bit(fmu_path):
    out = run("state", fmu_path)
    assert out["first"] == out["second"] == out["third"]
    assert len(out["first"]) == 200 and out["first"][0] != out["first"][-1]


def test_reset_restarts_cleanly(fmu_path):
    out = run("reset", fmu_path)
    assert out["runs"][0] == out["runs"][1]


def test_two_instances_stay_independent(fmu_path, fig3, fig3_model):
    e, _ = fig3_model
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    a = {f"dq0[{i + 1}]": q0[i] for i in range(9)} | {f"dqdot0[{i + 1}]": qdot0[i] for i in range(9)}
    b = {f"dq0[{i + 1}]": 0.0 for i in range(9)} | {f"dqdot0[{i + 1}]": 0.0 for i in range(9)} | {"dq0[4]": 0.2}
    out = run("two_instances", fmu_path, {"a": a, "b": b})
    # Stepped alternately in one process, each instance gives exactly what it gives alone.
    assert out["a"] == out["a_alone"] and out["b"] == out["b_alone"]
    assert not np.allclose(np.array(out["a"]), np.array(out["b"]))


@pytest.mark.parametrize("start, message", [
    ({"body1.mass": -1.0}, "body1.mass: must be > 0"),
    ({"cable[2].AE": 0.0}, r"cable[2].AE: must be > 0"),
    ({"cable[3].l0": -3.0}, r"cable[3].l0: must be > 0"),
    ({"body2.inertia[1,2]": 5.0e4}, "body2.inertia: must be symmetric"),
    ({"body1.inertia[1,1]": 1.0e7}, "triangle inequality"),
    ({"rtol": 0.5}, "rtol: must be a number between"),
])
def test_bad_parameters_end_initialisation_with_a_clear_message(fmu_path, start, message):
    out = run("bad", fmu_path, {"start_values": start})
    assert "fmi2ExitInitializationMode failed with status 3 (error)" in out["status"]
    assert any(message in m and "initialisation failed" in m for m in out["log"]), out["log"]


@pytest.mark.parametrize("name, value", [("spin_rate", float("nan")), ("cable[1].AE", float("nan")),
                                         ("body2.inertia[2,3]", float("-inf")), ("dq0[2]", float("inf"))])
def test_a_non_finite_parameter_is_refused_when_set(fmu_path, name, value):
    out = run("bad", fmu_path, {"start_values": {name: value}})
    assert "fmi2SetReal failed with status 3 (error)" in out["status"]
    assert any(f"fmi2SetReal: {name} = {value:.17g}: must be finite" in m for m in out["log"]), out["log"]


def test_a_failed_initialisation_keeps_its_reason(fmu_path):
    # the spin rate past the cables' centrifugal limit (0.8826 rad/s) ends initialisation
    out = run("simulate", fmu_path, dict(stop_time=1.0, outputs=["q[1]"], start_values={"spin_rate": 2.0},
                                         expect_error=True))
    assert "fmi2ExitInitializationMode failed with status 3 (error)" in out["error"]
    assert any(m.startswith("fmi2ExitInitializationMode: no equilibrium: spin_rate 2 rad/s is at or beyond the "
                            "centrifugal limit 0.8826") for m in out["log"]), out["log"]


def test_messages_logged_before_a_failure_come_first_and_the_failure_keeps_its_reason(python_fmu):
    # rtol set beside the host's tolerance logs a warning; the spin rate, past the cables'
    # centrifugal limit (0.885 rad/s), then ends initialisation.
    fmu_path = python_fmu
    out = run("simulate", fmu_path, dict(stop_time=1.0, outputs=["q[1]"], start_values={"rtol": 1e-6, "spin_rate": 2.0},
                                         expect_error=True))
    assert "fmi2ExitInitializationMode failed with status 3 (error)" in out["error"]
    warning = next(i for i, m in enumerate(out["log"]) if "rtol = 1e-06 is overridden" in m)
    error = next(i for i, m in enumerate(out["log"]) if m.startswith("fmi2ExitInitializationMode: initialisation "
                                                                         "failed: ") and "spin" in m)
    assert warning < error, out["log"]


@pytest.mark.parametrize("name, value", [("cable[2].AE", 1000.0), ("spin_rate", 0.2), ("dq0[1]", 0.01)])
def test_fixed_parameter_changed_after_initialisation_is_an_error(fmu_path, name, value):
    out = run("fixed_after_init", fmu_path, {"name": name, "value": value})
    assert out["status"] == 3                        # fmi2Error
    assert out["after"] == out["before"] != value
    assert any(f"fmi2SetReal: {name} = {value:.17g}: a fixed parameter cannot be changed after initialisation" in m
               for m in out["log"]), out["log"]
    # FMI 2.0: after fmi2Error the instance cannot go on (the Reference FMUs' state machine);
    # fmi2Reset starts it again
    assert "fmi2DoStep failed with status 3" in out["step"]
    assert any("fmi2DoStep: Illegal call sequence" in m for m in out["log"]), out["log"]
    assert np.isfinite(out["q1_after_reset"]).all()


def test_the_hosts_tolerance_is_the_integrators(fmu_path):
    # fmpy passes the default experiment's tolerance (1e-10) unless told otherwise; a host
    # tolerance of 1e-5 must change the run by about that much, and no more.
    outputs = ["q[1]", "separation"]
    ref, _ = simulate_fmu(fmu_path, 100.0, outputs)
    loose, _ = simulate_fmu(fmu_path, 100.0, outputs, relative_tolerance=1e-5)
    same, _ = simulate_fmu(fmu_path, 100.0, outputs, relative_tolerance=1e-10)
    assert np.array_equal(same["q[1]"], ref["q[1]"])
    dev = np.abs(loose["q[1]"] - ref["q[1]"]).max() / np.abs(ref["q[1]"]).max()
    assert 1e-9 < dev < 1e-3, dev
    # An explicit rtol parameter loses to the host's tolerance, with a warning.
    _, log = simulate_fmu(fmu_path, 1.0, outputs, {"rtol": 1e-6})
    assert any("rtol = 1e-06 is overridden by the tolerance 1e-10" in m for m in log), log
    out = run("simulate", fmu_path, dict(stop_time=1.0, outputs=outputs, relative_tolerance=0.5, expect_error=True))
    assert "fmi2ExitInitializationMode failed with status 3" in out["error"], out
    assert any("fmi2SetupExperiment: tolerance: must be a number between 1e-14 and 0.01, got 0.5" in m
               for m in out["log"]), out["log"]


def test_integrator_failure_in_a_step_leaves_the_last_good_point(fmu_path):
    out = run("step_failure", fmu_path, {"torque": 1e300})
    assert out["status"] == 2                        # fmi2Discard
    assert any("fmi2DoStep: integration failed at t = 1 s" in m for m in out["log"]), out["log"]
    assert out["after"] == out["before"] and out["last_time"] == 1.0
    # Once the torque is back, the run continues as if nothing had happened, to the
    # integrator's tolerance (a restart at t = 1 changes its steps, not its accuracy).
    resumed, plain = np.array(out["resumed"]), np.array(out["plain"])
    assert np.allclose(resumed, plain, rtol=1e-8, atol=1e-12 * np.abs(plain).max())


def test_the_python_slave_runs_in_a_fresh_venv_without_cablestation(python_fmu, tmp_path):
    import scipy
    fmu_path = python_fmu
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    pins = [f"numpy=={np.__version__}", f"scipy=={scipy.__version__}", f"fmpy=={fmpy.__version__}"]
    subprocess.run([py, "-m", "pip", "install", "--quiet", *pins], check=True, timeout=900)
    probe = subprocess.run([py, "-c", "import cablestation"], capture_output=True, cwd=tmp_path)
    assert probe.returncode != 0                     # really without cablestation
    cols, _ = simulate_fmu(fmu_path, 20.0, ["q[1]", "separation"], python=py, cwd=tmp_path)
    ref, _ = simulate_fmu(fmu_path, 20.0, ["q[1]", "separation"])
    assert np.array_equal(cols["separation"], ref["separation"])


def test_reference_files_validate_with_fmpy(tmp_path):
    # As a user would: the build script with --with-reference, then a cross-check run.
    path = tmp_path / "CableStation.fmu"
    script = Path(__file__).resolve().parent.parent / "build_fmu.py"
    subprocess.run([sys.executable, str(script), "fig3", "-o", str(path), "--with-reference"], check=True,
                   capture_output=True)
    files = [tmp_path / f for f in ("CableStation_ref.csv", "CableStation_in.csv", "CableStation_ref.opt",
                                    "ReadMe.txt")]
    assert all(f.exists() for f in files)
    header = files[0].read_text().splitlines()[0].split(",")
    assert header[0] == '"time"' and len(header) <= 11
    out = run("crosscheck", path)
    assert not [w for w in out["warnings"] if "missing input" in w], out["warnings"]     # every input is in the file
    assert out["end"] == pytest.approx(out["stop"])
    assert out["rel_out"] == 0.0
    # and beyond fmpy's band check: the FMU reproduces the library's run with a torque input
    assert max(out["deviation"].values()) < 1e-6, out["deviation"]


def test_second_checker_fmutool_finds_no_problem(fmu_path):
    # fmu-manipulation-toolbox's checker: XML schema conformity and FMI-2 semantic checks.
    import shutil
    tool = shutil.which("fmutool") or str(Path(sys.executable).with_name("fmutool"))
    if not Path(tool).exists():
        pytest.skip("fmutool (fmu-manipulation-toolbox) is not installed")
    proc = subprocess.run([tool, "-input", str(fmu_path), "-check"], capture_output=True, text=True, timeout=300)
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "seems to be compliant with FMI-2.0" in text and "No semantic error" in text, text
    assert "ERROR" not in text, text


def test_without_a_c_compiler_the_build_warns_and_falls_back(tmp_path, monkeypatch):
    from pythonfmu import builder

    from cablestation.fmu import FmuBuildWarning, build, engine
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.warns(FmuBuildWarning) as caught:
        path = build("fig3", tmp_path / "CableStation.fmu")
    texts = [str(w.message) for w in caught]
    assert any("the native FMU cannot be built here (no C compiler for linux64" in t and "Python-slave FMU" in t
               for t in texts), texts
    assert any("falls back to pythonfmu 0.7.0's binary" in t and "LD_PRELOAD" in t for t in texts), texts
    assert engine(path) == "python"
    pythonfmu_binary = next((Path(builder.__file__).parent / "resources" / "binaries" / "linux64").glob("*.so"))
    assert zipfile.ZipFile(path).read("binaries/linux64/CableStation.so") == pythonfmu_binary.read_bytes()


def test_the_python_slaves_layer_replaces_pythonfmus_binary_and_links_no_python(python_fmu, tmp_path):
    from pythonfmu import builder
    fmu_path = python_fmu
    pythonfmu_binary = next((Path(builder.__file__).parent / "resources" / "binaries" / "linux64").glob("*.so"))
    native = zipfile.ZipFile(fmu_path).read("binaries/linux64/CableStation.so")
    assert native != pythonfmu_binary.read_bytes()
    info = json.loads(zipfile.ZipFile(fmu_path).read("resources/python.json"))
    md = fmpy.read_model_description(str(fmu_path))
    assert info["guid"] == md.guid and info["executable"] == sys.executable and Path(info["libpython"]).is_file()
    # Loadable by a process without libpython (RTLD_NOW resolves every symbol at load).
    lib = tmp_path / "CableStation.so"
    lib.write_bytes(native)
    probe = subprocess.run(["/bin/sh", "-c", f"command -v ldd >/dev/null && ldd -r {lib}"], capture_output=True,
                           text=True)
    if probe.returncode == 0:
        assert "undefined symbol" not in probe.stdout + probe.stderr and "libpython" not in probe.stdout



# ---------------------------------------------------------------- winches and cuts (issue 11)
WINCH_OUT = Q_OUT + ["separation"] + [f"tension[{k}]" for k in range(1, 5)] \
    + [f"cable[{k}].l0_now" for k in range(1, 5)] + ["winch_power", "energy"]


def case1_start(fig3, fig3_model):
    e, _ = fig3_model
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    return {f"dq0[{i + 1}]": q0[i] for i in range(9)} | {f"dqdot0[{i + 1}]": qdot0[i] for i in range(9)}


def fmu_columns(out):
    rows = np.array(out["rows"])
    return {name: rows[:, j] for j, name in enumerate(WINCH_OUT)}


def assert_follows(cols, r, names, rel):
    """Each FMU output within rel of its size over the run from the library's response."""
    lib = {"separation": r.separation} | {f"q[{i + 1}]": r.q[:, i] for i in range(9)} \
        | {f"tension[{k + 1}]": r.tensions[:, k] for k in range(4)} | {f"cable[{k + 1}].l0_now": r.l0[:, k]
                                                                       for k in range(4)}
    for name in names:
        size = max(np.abs(lib[name]).max(), 1e-300)
        assert np.abs(cols[name] - lib[name]).max() <= rel * size, name


def test_constant_payout_through_the_fmu_follows_the_librarys_schedule(fmu_path, fig3, fig3_model):
    from cablestation import Station
    from cablestation.case import Scenario, Winch
    rates = np.array([0.01, 0.01, -0.005, 0.0])           # m/s, from t = 0
    start = case1_start(fig3, fig3_model) | {f"winch[{k + 1}].rate": rates[k] for k in range(4)}
    out = run("inputs", fmu_path, dict(start_values=start, h=0.1, stop=60.0, events=[], outputs=WINCH_OUT))
    cols = fmu_columns(out)
    sc = fig3.scenario("case1")
    lib = Scenario(dq=sc.dq, rates=sc.rates, separation=sc.separation,
                   winch=[Winch(k + 1, [0.0, 60.0], [fig3.l0[k], fig3.l0[k] + 60.0 * rates[k]]) for k in range(4)])
    r = Station(fig3).simulate(lib, t=np.linspace(0.0, 60.0, 601))
    assert_follows(cols, r, Q_OUT + ["separation", "tension[1]", "tension[3]", "cable[1].l0_now",
                                    "cable[3].l0_now", "cable[4].l0_now"], 1e-10)
    assert cols["cable[1].l0_now"][-1] == pytest.approx(fig3.l0[0] + 0.6, rel=1e-14)
    assert np.abs(cols["winch_power"]).max() > 10.0


def test_a_cut_through_the_fmu_follows_the_librarys_cut_scenario(fmu_path, fig3, fig3_model):
    from cablestation import Station
    start = case1_start(fig3, fig3_model)
    events = [[10.0, {"cable[1].cut": True}], [20.0, {"cable[1].cut": False}]]    # False does not mend it
    out = run("inputs", fmu_path, dict(start_values=start, h=0.1, stop=40.0, events=events, outputs=WINCH_OUT,
                                       booleans=["cable[1].cut", "cable[2].cut"]))
    cols = fmu_columns(out)
    r = Station(fig3).simulate("cut1", t=np.linspace(0.0, 40.0, 401))
    assert_follows(cols, r, Q_OUT + ["separation", "tension[1]", "tension[2]", "tension[4]"], 1e-10)
    assert (cols["tension[1]"][101:] == 0).all() and (cols["tension[1]"][:101] > 0).all()
    assert out["booleans"] == [True, False]


def test_the_fmus_energy_changes_by_the_winch_work(fmu_path, fig3, fig3_model):
    # Reel cables in (they stay taut: P_winch is smooth within each constant-rate interval),
    # the rates changing at 4 s and 8 s; W = ∫ winch_power dt by Simpson's rule on the FMU's
    # outputs every 0.02 s, interval by interval (error ~1e-8 J here, h^4 P''''/180 over 12 s).
    start = case1_start(fig3, fig3_model) | {"rtol": 1e-12}
    events = [[0.0, {f"winch[{k}].rate": -0.02 for k in range(1, 5)}],
              [4.0, {"winch[1].rate": -0.05, "winch[2].rate": 0.0}],
              [8.0, {"winch[3].rate": -0.01, "winch[4].rate": -0.04}]]
    h = 0.02
    out = run("inputs", fmu_path, dict(start_values=start, h=h, stop=12.0, events=events, outputs=WINCH_OUT))
    cols = fmu_columns(out)
    assert (np.column_stack([cols[f"tension[{k}]"] for k in range(1, 5)]) > 0).all()
    P = cols["winch_power"]
    W = 0.0
    for a in (0, 200, 400):                           # 4 s = 200 steps per interval
        # The output after each step carries that step's rates; the power at the interval's
        # start (the state with the new rates) is the quadratic through the next three outputs
        # extrapolated back, an O(h^3) value in an O(h^4) rule.
        seg = P[a + 1:a + 201]
        f = np.r_[3 * seg[0] - 3 * seg[1] + seg[2], seg]
        W += h / 3 * (f[0] + 4 * f[1:-1:2].sum() + 2 * f[2:-1:2].sum() + f[-1])
    dE = cols["energy"][-1] - cols["energy"][0]
    assert W > 1000.0
    assert abs(dE - W) <= 1e-9 * W                   # measured 7e-11 (rtol 1e-12)


def test_winch_inputs_the_fmu_cannot_follow_are_refused_with_a_reason(fmu_path, fig3):
    # the linear mode takes no winch or cut inputs: an error naming them
    out = run("inputs", fmu_path, dict(start_values={"linear": True}, h=0.1, stop=1.0, expect_error=True,
                                       events=[[0.5, {"winch[2].rate": 0.01}]], outputs=["q[1]"]))
    assert "error" in out and out["time"] == pytest.approx(0.5)
    assert any("the linear mode takes no winch or cut inputs" in m for m in out["log"]), out["log"]
    # a winch reeling cable 1 in to zero length: that step is discarded, the FMU stays before it
    rate = -2.0                                            # m/s: cable 1 (l0 = 35.97 m) is gone at 17.98 s
    out = run("inputs", fmu_path, dict(start_values={"winch[1].rate": rate}, h=1.0, stop=30.0, expect_error=True,
                                       events=[], outputs=["cable[1].l0_now"]))
    assert out["time"] == 17.0 and out["rows"][-1][0] == pytest.approx(fig3.l0[0] + 17 * rate, rel=1e-12)
    assert any("cable 1: its winch reels it in to zero unstretched length" in m for m in out["log"]), out["log"]


def test_a_python_slaves_core_left_in_sys_modules_keeps_its_compiled_path(tmp_path, fig3):
    # A Python host keeps the modules of an FMU it loaded, and fmpy deletes the extraction
    # folder they came from. A later instance in the same process reuses those modules: its
    # compiled path must not look for their deleted files (it did, and quietly ran the numpy
    # path). An FMU of its own (rtol 3e-10: another tag) so that no earlier test compiled it.
    pytest.importorskip("numba")
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = fmu.build(fig3, tmp_path / "Own.fmu", scenario=None, rtol=3e-10, engine="python")
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="load")
    slave.instantiate()                       # imports the slave and its core from unzipdir
    slave.freeInstance()
    shutil.rmtree(unzipdir)
    core = next(name for name, m in sys.modules.items() if name.startswith("cablestation_core_")
                and "." not in name and str(Path(m.__file__)).startswith(str(Path(unzipdir).resolve())))
    nonlinear = importlib.import_module(core + ".nonlinear")
    propagator = importlib.import_module(core + ".propagator")
    assert propagator.compiled_kernel(nonlinear.Model(fig3)) is not None
