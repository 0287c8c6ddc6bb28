"""The native FMI 2.0 layer (fmu_src/native/fmi2.c) on a mock core, in real hosts.

The mock (tests/native: cs_model.h, mock_core.c, modelDescription.xml) is a damped two-mass
oscillator with a Boolean input that cuts the coupling, written to the core's contract, so
that the layer is tested without the compiled core. Its exact solution is exp(A t) x0 (A from
the equations in cs_model.h), computed here with scipy: independent of the C code and of
the hosts' integrators.

- tests/native/host_sequences.c: every illegal call sequence of issues 16 and 17, states,
  threads (C, Linux and, under wine, win64);
- fmpy (Co-Simulation and Model Exchange with CVode), fmuCheck (-k cs, -k me), OMSimulator
  (both modes), each against the exact solution.
Each test skips, with its reason, when its tool is missing.
"""

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import hosts
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

NATIVE = Path(__file__).with_name("native")
LAYER = hosts.ROOT / "fmu_src" / "native" / "fmi2.c"
MINGW = "x86_64-w64-mingw32-gcc"
WINE = shutil.which("wine64") or next((p for p in ["/usr/lib/wine/wine64"] if Path(p).is_file()), None)
fmpy = pytest.importorskip("fmpy")   # its c-code folder holds the FMI 2.0 headers the builds use
pytestmark = pytest.mark.fmu
FLAGS = ["-std=c11", "-Wall", "-Wextra", "-Werror", "-O2"]

# The mock's start values (tests/native/cs_model.h, CS_MEM_START)
M1, M2, K1, K2, C1, C2 = 1.0, 0.5, 4.0, 2.0, 0.1, 0.05
X0 = np.array([1.0, -0.5, 0.0, 0.0])
CHECKS = [
    "dostep_before_initialisation",
    "initialisation_out_of_order",
    "setup_experiment_after_initialisation",
    "tolerance_zero",
    "deserialise_bad_bytes",
    "fmu_states",
    "unknown_value_reference",
    "bad_steps",
    "terminate_once",
    "after_error_only_allowed",
    "setting_variables",
    "initialisation_problems",
    "outputs_before_initialisation",
    "failed_step_rolls_back",
    "core_warning_names_a_field",
    "core_fault",
    "reset_gives_a_fresh_instance",
    "logging",
    "me_illegal_sequences",
    "me_flow",
]


def system_matrix(coupled):
    """A of y' = A y for y = (x1, x2, v1, v2), the mock's equations (cs_model.h), force = 0."""
    k2, c2 = (K2, C2) if coupled else (0.0, 0.0)
    return np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                     [-(K1 + k2) / M1, k2 / M1, -(C1 + c2) / M1, c2 / M1],
                     [k2 / M2, -k2 / M2, c2 / M2, -c2 / M2]])


def exact(t, t_cut=np.inf):
    """The mock's exact state at times t (shape (n, 4)), coupled until t_cut and free after."""
    y_cut = expm(system_matrix(True) * min(t_cut, 1e300)) @ X0 if np.isfinite(t_cut) else None
    return np.array([expm(system_matrix(True) * s) @ X0 if s <= t_cut
                     else expm(system_matrix(False) * (s - t_cut)) @ y_cut for s in np.atleast_1d(t)])


def exact_on_grid(n, dt, t_cut):
    """exact() at the times k dt, k = 0..n, by stepping with exp(A dt) (n expm would take seconds)."""
    steps = {c: expm(system_matrix(c) * dt) for c in (True, False)}
    y, out = X0, [X0]
    for k in range(n):
        t0, t1 = k * dt, (k + 1) * dt
        if t0 < t_cut < t1:
            y = expm(system_matrix(False) * (t1 - t_cut)) @ expm(system_matrix(True) * (t_cut - t0)) @ y
        else:
            y = steps[t1 <= t_cut] @ y
        out.append(y)
    return np.array(out)


def fmi_headers():
    return Path(fmpy.__file__).parent / "c-code"


def compile_c(cc, out, sources, extra=()):
    proc = subprocess.run([cc, *FLAGS, "-I", str(NATIVE), "-I", str(fmi_headers()), *map(str, sources), *extra,
                           "-o", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0 and not proc.stderr, f"{cc} {out.name}:\n{proc.stderr}"
    return out


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    """The mock FMU (binaries/linux64, and binaries/win64 when mingw is installed) and the host."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if not cc:
        pytest.skip("no C compiler (cc or gcc) on PATH")
    d = tmp_path_factory.mktemp("fmilayer")
    so = compile_c(cc, d / "CableStation.so", [LAYER, NATIVE / "mock_core.c"],
                   ["-fPIC", "-shared", "-fvisibility=hidden", "-lm"])
    host = compile_c(cc, d / "host_sequences", [NATIVE / "host_sequences.c"], ["-ldl", "-lpthread", "-lm"])
    dll = None
    if shutil.which(MINGW):
        dll = compile_c(MINGW, d / "CableStation.dll", [LAYER, NATIVE / "mock_core.c"], ["-shared", "-static-libgcc"])
    fmu = d / "mock.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.write(NATIVE / "modelDescription.xml", "modelDescription.xml")
        z.write(so, "binaries/linux64/CableStation.so")
        if dll:
            z.write(dll, "binaries/win64/CableStation.dll")
    return {"dir": d, "so": so, "host": host, "dll": dll, "fmu": fmu}


def run(cmd, **kw):
    return subprocess.run(list(map(str, cmd)), capture_output=True, text=True, timeout=300, **kw)


@pytest.fixture(scope="module")
def sequences(build):
    proc = run([build["host"], build["so"], "checks"])
    assert proc.returncode in (0, 1), hosts.describe(proc)
    return proc.stdout


def test_the_host_runs_every_check(sequences):
    names = [line.split()[1].rstrip(":") for line in sequences.splitlines()]
    assert names == CHECKS


@pytest.mark.parametrize("name", CHECKS)
def test_call_sequence(sequences, name):
    line = next(ln for ln in sequences.splitlines() if ln.split()[1].rstrip(":") == name)
    assert line == f"ok {name}", line


def test_threads_give_the_bits_of_one_instance(build):
    proc = run([build["host"], build["so"], "threads"])
    assert proc.returncode == 0 and proc.stdout.startswith("ok threads"), hosts.describe(proc)


def test_call_sequences_under_address_and_undefined_behaviour_sanitizers(build):
    """The host's checks and threads again with the layer, the mock and the host built with
    -fsanitize=address,undefined: any out-of-bounds access, use after free or undefined
    behaviour on those paths aborts the host."""
    cc = shutil.which("cc") or shutil.which("gcc")
    d, san = build["dir"], ["-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]
    probe = subprocess.run([cc, *san, "-x", "c", "-", "-o", str(d / "probe")], input="int main(void){return 0;}",
                           capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"{cc} cannot build with the sanitizers: {probe.stderr[-300:]}")
    so = compile_c(cc, d / "asan.so", [LAYER, NATIVE / "mock_core.c"], [*san, "-fPIC", "-shared", "-lm"])
    host = compile_c(cc, d / "asan_host", [NATIVE / "host_sequences.c"], [*san, "-ldl", "-lpthread", "-lm"])
    for what in ("checks", "threads"):
        proc = run([host, so, what], env={**hosts.clean_env(), "ASAN_OPTIONS": "detect_leaks=0"})
        assert proc.returncode == 0 and "runtime error" not in proc.stderr, hosts.describe(proc)
        assert all(ln.startswith("ok ") for ln in proc.stdout.splitlines()), proc.stdout


def test_binary_exports_fmi2_only_and_needs_glibc_2_17(build):
    if not shutil.which("objdump") or not shutil.which("nm"):
        pytest.skip("objdump and nm (binutils) are needed")
    exported = run(["nm", "-D", "--defined-only", build["so"]]).stdout.split()[2::3]
    assert exported and all(name.startswith("fmi2") for name in exported), exported
    assert len(exported) == 44   # every function of fmi2Functions.h, ME and CS
    versions = set(re.findall(r"GLIBC_([0-9.]+)", run(["objdump", "-T", build["so"]]).stdout))
    too_new = [v for v in versions if tuple(map(int, v.split("."))) > (2, 17)]
    assert versions and not too_new, versions
    assert "python" not in run(["readelf", "-d", build["so"]]).stdout.lower()


def test_model_description_valid(build):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(build["fmu"])) == []


CUT_INPUT = np.array([(0.0, 0.0, False), (4.95, 0.0, True)], dtype=[("time", float), ("force", float), ("cut", bool)])


def test_fmpy_co_simulation_is_exact(build):
    """fmpy steps at 0.1 s and to the input's change at 4.95 s, where the cut takes effect at
    the start of the next step. The mock's RK4 at 1 ms sub-steps: error ~ (w h)^4 w t / 120
    ~ 1e-11 for w < 3 rad/s over 10 s (seen: 1e-11 m); 1e-9 m holds that with margin, and
    fails for a cut one step late (0.07 m)."""
    from fmpy import simulate_fmu
    r = simulate_fmu(str(build["fmu"]), fmi_type="CoSimulation", stop_time=10.0, output_interval=0.1,
                     input=CUT_INPUT, output=["x1", "x2", "v1", "v2", "is_cut"])
    y = exact(r["time"], t_cut=4.95)
    assert np.max(np.abs(np.column_stack([r["x1"], r["x2"], r["v1"], r["v2"]]) - y)) < 1e-9
    assert not r["is_cut"][r["time"] <= 4.95].any() and r["is_cut"][r["time"] > 4.95].all()


def test_fmpy_model_exchange_is_exact_and_finds_each_event(build):
    """CVode at rtol 1e-12: within 1e-8 m of the exact solution (its error falls with its
    tolerance: seen 3e-9 m at 1e-12, 2e-7 m at 1e-10, 2e-5 m at 1e-8); the cut at the input's
    4.95 s through the event iteration (a cut 1 ms late is off by 1e-3 m); a state event at each
    root of the event indicator x1, found to 1e-6 s."""
    from fmpy import simulate_fmu
    r = simulate_fmu(str(build["fmu"]), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-12,
                     stop_time=10.0, output_interval=0.1, input=CUT_INPUT, output=["x1", "x2", "v1", "v2"])
    t = r["time"]
    y = exact(t, t_cut=4.95)
    assert np.max(np.abs(np.column_stack([r["x1"], r["x2"], r["v1"], r["v2"]]) - y)) < 1e-8
    off_grid = np.unique(t[np.abs(t * 10 - np.round(t * 10)) > 1e-6])
    grid = np.arange(1001) * 0.01
    x1 = exact_on_grid(1000, 0.01, t_cut=4.95)[:, 0]
    roots = [brentq(lambda s: exact(s, 4.95)[0, 0], grid[i], grid[i + 1], xtol=1e-12)
             for i in np.nonzero(np.sign(x1[:-1]) != np.sign(x1[1:]))[0]]
    assert len(roots) >= 4
    expected = np.sort(np.r_[roots, 4.95])
    assert off_grid.shape == expected.shape and np.max(np.abs(off_grid - expected)) < 1e-6, (off_grid, expected)


def test_fmpy_states_round_trip(build):
    """Through fmpy's FMU2Slave: a serialised state restored in a new instance continues with
    the same bits as the original."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(build["fmu"]))
    unzipped = extract(str(build["fmu"]), unzipdir=str(build["dir"] / "unzipped"))
    vr = [v.valueReference for v in md.modelVariables if v.name in ("x1", "x2", "energy")]

    def slave():
        s = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="CableStation", instanceName="s")
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s

    a, b = slave(), slave()
    a.doStep(0.0, 1.5)
    data = a.serializeFMUstate(a.getFMUstate())
    b.setFMUstate(b.deSerializeFMUstate(data))
    a.doStep(1.5, 0.5)
    b.doStep(1.5, 0.5)
    assert np.array(a.getReal(vr)).tobytes() == np.array(b.getReal(vr)).tobytes()
    for s in (a, b):
        s.terminate()
        s.freeInstance()


def fmucheck(build, kind, step, workdir, inputs=None):
    if not hosts.FMUCHECK.is_file():
        pytest.skip(f"fmuCheck not found at {hosts.FMUCHECK}")
    workdir.mkdir(exist_ok=True)
    out, log = workdir / "out.csv", workdir / "log.txt"
    given = []
    if inputs:   # Booleans as 0 and 1: fmuCheck reads "0.0" in a Boolean column as an error
        (workdir / "in.csv").write_text(inputs)
        given = ["-i", workdir / "in.csv"]
    proc = run([hosts.FMUCHECK, "-k", kind, "-s", "10", "-h", repr(step), "-l", "3", *given, "-o", out, "-e", log,
                build["fmu"]], env=hosts.clean_env(), cwd=workdir)
    text = log.read_text()
    assert proc.returncode == 0, hosts.describe(proc)
    assert "\t0 Error(s)" in text and "\t0 Warning(s)" in text, text[-3000:]
    return hosts.read_csv(out)


def test_fmucheck_co_simulation(build):
    r = fmucheck(build, "cs", 0.01, build["dir"] / "fmucheck_cs")
    y = exact(r["time"][-1:])
    assert np.max(np.abs([r["x1"][-1] - y[0, 0], r["x2"][-1] - y[0, 1]])) < 1e-9   # as for fmpy above


FMUCHECK_CUT = '"time","force","cut"\n0.0,0.0,0\n4.9505,0.0,1\n10.0,0.0,1\n'


def test_fmucheck_replays_a_cut_from_an_input_file(build):
    """The cut from fmuCheck's input file, changed at 4.9505 s between its 1 ms steps, takes
    effect at the next step, 4.951 s (exact to 1e-9 m as above; a step early or late is off by
    3e-7 m); in ME (forward Euler) it reaches the event iteration."""
    r = fmucheck(build, "cs", 1e-3, build["dir"] / "fmucheck_cs_cut", FMUCHECK_CUT)
    assert abs(r["x2"][-1] - exact([10.0], t_cut=4.951)[0, 1]) < 1e-9
    assert r["is_cut"][r["time"] < 4.9505].max() == 0 and r["is_cut"][-1] == 1
    r = fmucheck(build, "me", 1e-3, build["dir"] / "fmucheck_me_cut", FMUCHECK_CUT)
    assert r["is_cut"][r["time"] < 4.9505].max() == 0 and r["is_cut"][-1] == 1


def test_fmucheck_model_exchange_converges_at_first_order(build):
    """fmuCheck integrates ME with forward Euler: its error at t = 10 s must be small and halve
    with the step (first order), which it does only if the derivatives are the mock's."""
    errors = []
    for k, h in enumerate((2e-3, 1e-3)):
        r = fmucheck(build, "me", h, build["dir"] / f"fmucheck_me{k}")
        errors.append(abs(r["x1"][-1] - exact(r["time"][-1:])[0, 0]))
    assert errors[0] < 0.05 and 1.8 < errors[0] / errors[1] < 2.2, errors   # seen 0.026 and 2.04


@pytest.fixture(scope="module")
def oms(tmp_path_factory):
    exe = hosts.unpack_omsimulator(tmp_path_factory.mktemp("oms"))
    if exe is None:
        pytest.skip(f"OMSimulator not found at {hosts.OMS_ARCHIVE}")
    return exe


@pytest.mark.parametrize("mode, tol", [("cs", 1e-9), ("me", 1e-6)])
def test_omsimulator(build, oms, mode, tol):
    """OMSimulator's command line in each mode (it takes ME when an FMU offers both), against
    the exact solution: CS as for fmpy; ME with OMSimulator's CVODE at its default rtol 1e-4
    and 10 ms output steps, seen to agree with the exact solution to 2e-8 m."""
    workdir = build["dir"] / f"oms_{mode}"
    workdir.mkdir()
    proc = hosts.omsimulator(oms, [build["fmu"], f"--mode={mode}", "--stopTime=10", "--stepSize=0.01",
                                   "--resultFile=out.csv"], workdir)
    assert proc.returncode == 0 and "error" not in (proc.stdout + proc.stderr).lower(), hosts.describe(proc)
    assert ("co-simulation" if mode == "cs" else "model-exchange") in proc.stdout
    r = hosts.read_csv(workdir / "out.csv")
    name = next(k for k in r if k.endswith("x1"))
    assert r["time"][-1] == pytest.approx(10.0, abs=1e-9)
    assert abs(r[name][-1] - exact([10.0])[0, 0]) < tol


LUA_SYSTEM = """oms_setCommandLineOption("--suppressPath=true")
oms_newModel("m")
oms_addSystem("m.root", {system})
oms_addSubModel("m.root.a", "{fmu}")
oms_addSubModel("m.root.b", "{fmu}")
oms_addConnection("m.root.a.x1", "m.root.b.force")
oms_setReal("m.root.a.k1", 5.0)
oms_setStopTime("m", 5)
{step}
oms_setResultFile("m", "")
oms_instantiate("m")
oms_initialize("m")
print("initialised", oms_getReal("m.root.b.x1"), oms_getReal("m.root.a.omega1"))
oms_simulate("m")
print("simulated", oms_getReal("m.root.a.x1"), oms_getReal("m.root.b.x2"))
oms_terminate("m")
oms_delete("m")
"""


@pytest.mark.parametrize("system, step", [
    ("oms_system_wc", 'oms_setFixedStepSize("m.root", 0.01)'),
    ("oms_system_sc", 'oms_setVariableStepSize("m.root", 1e-6, 1e-12, 0.01)\noms_setTolerance("m.root", 1e-10)')])
def test_omsimulator_system_reads_outputs_in_initialisation(build, oms, system, step):
    """Two instances, a's output x1 wired to b's input force, in a weakly coupled system (CS)
    and a strongly coupled one (ME, CVODE): OMSimulator reads a.x1 during initialisation
    (issue 16: NaN there failed every such system). a alone (k1 = 5) is exact to 1e-6 m (seen
    3e-12 and 2e-8). OMSimulator passes b its input once per step in both systems (seen: one
    fmi2SetReal per integrator step in sc), so b.x2 carries a coupling error of order the step
    (seen 3.4e-3 m of 0.86 m); 1e-2 m still fails for an input never applied (b.x2 = 0.19)."""
    workdir = build["dir"] / f"oms_{system}"
    workdir.mkdir()
    proc = hosts.omsimulator_lua(oms, workdir, LUA_SYSTEM.format(system=system, fmu=build["fmu"], step=step))
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0 and "error" not in out.lower() and "warning" not in out.lower(), hosts.describe(proc)
    values = {ln.split()[0]: [float(v) for v in ln.split()[1:3]] for ln in proc.stdout.splitlines()
              if ln.startswith(("initialised", "simulated"))}
    assert values["initialised"] == [1.0, pytest.approx(np.sqrt(5.0), rel=1e-13)]
    A = np.zeros((8, 8))
    A[:4, :4], A[4:, 4:], A[7, 0] = system_matrix(True), system_matrix(True), 1.0 / M2
    A[2, 0] = -(5.0 + K2) / M1
    y = expm(A * 5.0) @ np.r_[X0, X0]
    a_x1, b_x2 = values["simulated"]
    assert abs(a_x1 - y[0]) < 1e-6 and abs(b_x2 - y[5]) < 1e-2, (a_x1 - y[0], b_x2 - y[5])


@pytest.fixture(scope="module")
def wine(build):
    if not build["dll"]:
        pytest.skip(f"{MINGW} not found (Debian package gcc-mingw-w64-x86-64)")
    if not WINE:
        pytest.skip("wine64 not found (Debian package wine64)")
    exe = compile_c(MINGW, build["dir"] / "host_sequences.exe", [NATIVE / "host_sequences.c"], ["-static-libgcc"])
    prefix = build["dir"] / "wineprefix"
    env = {**hosts.clean_env(), "WINEDEBUG": "-all", "WINEPREFIX": str(prefix), "HOME": str(build["dir"])}

    def on_windows(what):
        proc = run([WINE, exe, build["dll"], what], env=env, cwd=build["dir"])
        proc.stdout = proc.stdout.replace("\r\n", "\n")
        return proc
    return on_windows


def test_win64_runs_every_check_under_wine(wine):
    proc = wine("checks")
    assert proc.returncode == 0, hosts.describe(proc)
    assert [ln.split()[1] for ln in proc.stdout.splitlines()] == CHECKS
    assert all(ln.startswith("ok ") for ln in proc.stdout.splitlines()), proc.stdout


def test_win64_gives_the_digits_of_linux(build, wine):
    windows, linux = wine("run"), run([build["host"], build["so"], "run"])
    assert windows.returncode == 0 and linux.returncode == 0, hosts.describe(windows)
    assert windows.stdout == linux.stdout and len(linux.stdout.splitlines()) == 6


def test_win64_threads(wine):
    proc = wine("threads")
    assert proc.returncode == 0 and proc.stdout.startswith("ok threads"), hosts.describe(proc)


def test_win64_imports_only_the_system(build):
    if not build["dll"] or not shutil.which("x86_64-w64-mingw32-objdump"):
        pytest.skip("mingw's objdump is needed")
    table = run(["x86_64-w64-mingw32-objdump", "-p", build["dll"]]).stdout
    dlls = {ln.split(":")[1].strip() for ln in table.splitlines() if "DLL Name" in ln}
    assert dlls == {"KERNEL32.dll", "msvcrt.dll"}
