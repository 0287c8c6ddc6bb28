"""The FMU in real C/C++ hosts, each process started with nothing but the venv on PATH and
required to end normally: FMUComplianceChecker, OMSimulator (command line and Lua), and a
threaded C host of our own, for both engines (the native FMU and the Python-slave fallback).
tests/stress_hosts.py runs the same hosts 100 times each."""

import json
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import hosts
import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytest.importorskip("pythonfmu")
pytestmark = pytest.mark.fmu

RUNS = {"native": 20, "python": 5}   # consecutive runs per host in the default test run: the Python
                                      # slave's take 1-2 s each (tests/stress_hosts.py makes it 100)
STOP = 5.0
COMPARED = [f"q[{i}]" for i in range(1, 10)] + ["separation", "tension[1]", "omega1[3]", "energy"]


@pytest.fixture(scope="module", autouse=True)
def no_failed_ahead_of_time_build():
    """After this module's hosts ran, their embedded interpreters found the propagator's
    ahead-of-time module: no build failure is recorded beside it in the cache folder they use
    (their environment has no cache variables). An embedded interpreter's sysconfig has no
    EXT_SUFFIX, and a build for a name ending in "None" once failed there and was recorded."""
    import importlib.util
    from unittest import mock

    from cablestation import compiled
    yield
    if shutil.which("cc") is None or importlib.util.find_spec("numba") is None:
        return                         # no ahead-of-time module to find: nothing to check
    with mock.patch.dict(os.environ):
        os.environ.pop("CABLESTATION_CACHE_DIR", None)
        os.environ.pop("XDG_CACHE_HOME", None)
        failed = compiled.aot_path().parent / "failed"
    assert not failed.is_file(), failed.read_text()


@pytest.fixture(scope="session", params=["native", "python"])
def fmu_path(request, tmp_path_factory):
    from cablestation.fmu import build, native
    if request.param == "native" and native.missing():
        pytest.skip(f"the native FMU cannot be built here: {native.missing()}")
    path = build("fig3", tmp_path_factory.mktemp(f"hostfmu-{request.param}") / "CableStation.fmu",
                 engine=request.param)
    binary = zipfile.ZipFile(path).read("binaries/linux64/CableStation.so")
    pythonfmu_binary = next((Path(sys.modules["pythonfmu"].__file__).parent / "resources" / "binaries"
                             / "linux64").glob("*.so")).read_bytes()
    if binary == pythonfmu_binary:
        if not (shutil.which("cc") or os.environ.get("CC")):
            pytest.skip("no C compiler: the FMU carries pythonfmu's binary, which these hosts load only with "
                        "libpython preloaded")
        pytest.fail("the FMU carries pythonfmu's binary, not the native layer")
    return path


def engine_of(path):
    from cablestation.fmu import engine
    return engine(path)


@pytest.fixture(scope="session")
def reference(fmu_path):
    """fmpy's run of the same FMU (fresh process, clean environment)."""
    proc, cols = hosts.fmpy_simulate(fmu_path, STOP, COMPARED)
    assert proc.returncode == 0 and cols is not None, hosts.describe(proc)
    return cols


@pytest.fixture(scope="session")
def fmucheck():
    if not hosts.FMUCHECK.is_file():
        pytest.skip(f"fmuCheck is not at {hosts.FMUCHECK} (see ../shared/tools/README.md)")
    return hosts.FMUCHECK


@pytest.fixture(scope="session")
def oms(tmp_path_factory):
    exe = hosts.unpack_omsimulator(tmp_path_factory.mktemp("oms"))
    if exe is None:
        pytest.skip(f"OMSimulator's archive is not at {hosts.OMS_ARCHIVE} (see ../shared/tools/README.md)")
    return exe


def assert_matches(cols, reference, times):
    """Each output equals fmpy's at the same times, to 1e-12 of the signal's size."""
    idx = [int(np.argmin(np.abs(reference["time"] - t))) for t in times]
    assert np.allclose(reference["time"][idx], times, atol=1e-9)
    for name in COMPARED:
        ref = reference[name][idx]
        assert np.abs(cols[name] - ref).max() <= 1e-12 * max(np.abs(ref).max(), 1e-300), name


def test_fmucheck_runs_consecutively_and_matches_fmpy(fmu_path, fmucheck, reference, tmp_path):
    for k in range(RUNS[engine_of(fmu_path)]):
        proc, log, out = hosts.fmucheck(fmu_path, tmp_path, stop=STOP)
        assert proc.returncode == 0, f"run {k}: {hosts.describe(proc)}\n{log[-2000:]}"
        assert "Simulation finished successfully" in log and "0 warning(s) and error(s)" in log, log[-2000:]
        cols = hosts.read_csv(out)
        assert cols["time"][-1] == pytest.approx(STOP)
        assert_matches(cols, reference, cols["time"])


def test_fmpy_in_fresh_processes_exits_normally_and_reproduces_itself(fmu_path, reference):
    for k in range(RUNS[engine_of(fmu_path)]):
        proc, cols = hosts.fmpy_simulate(fmu_path, STOP, COMPARED)
        assert proc.returncode == 0 and cols is not None, f"run {k}: {hosts.describe(proc)}"
        for name in ["time", *COMPARED]:
            assert np.array_equal(cols[name], reference[name]), name


@pytest.mark.parametrize("name, value, message", [
    ("cable[2].AE", -5.0, r"fmi2ExitInitializationMode: initialisation failed: fig3: cable\[2\]\.AE: must be > 0, "
                          r"got -5(\.0)?\b"),
    # the native layer refuses a non-finite value when it is set, the Python slave at initialisation
    ("cable[1].AE", float("nan"), r"cable\[1\]\.AE(: must be finite, got nan| = nan: must be finite)"),
])
def test_fmucheck_reports_a_bad_parameter_by_name(fmu_path, fmucheck, tmp_path, name, value, message):
    inputs = hosts.write_inputs(tmp_path / "in.csv", {"time": [0.0, STOP], name: [value, value]})
    proc, log, _ = hosts.fmucheck(fmu_path, tmp_path, stop=STOP, inputs=inputs)
    # The checker's own verdict (exit 1: "Failed to initialize"), not a crash.
    assert proc.returncode == 1, hosts.describe(proc)
    assert "[logStatusError][FMU status:Error] fmi2" in log, log
    assert re.search(message, log) and "Failed to initialize FMU" in log, log


def test_fmucheck_gets_fmi2error_for_a_fixed_parameter_changed_after_initialisation(fmu_path, fmucheck,
                                                                                    tmp_path):
    # fmuCheck sets an input file's columns before initialisation and again at every step;
    # the same value again is accepted, a new one is an error.
    from cablestation.caseio import load_case
    from cablestation.fmu import case_data
    AE2 = case_data(load_case("fig3"))["AE"][1]
    inputs = hosts.write_inputs(tmp_path / "in.csv", {"time": [0.0, 1.0, 1.0, STOP],
                                                      "cable[2].AE": [AE2, AE2, 1000.0, 1000.0]})
    proc, log, out = hosts.fmucheck(fmu_path, tmp_path, stop=STOP, inputs=inputs)
    assert proc.returncode == 1, hosts.describe(proc)
    assert re.search(r"\[FMU status:Error\] fmi2SetReal: cable\[2\]\.AE = 1000(\.0)?: a fixed parameter cannot be "
                     r"changed after initialisation", log), log
    assert "FMU returned status: Error" in log, log
    assert 1.0 <= hosts.read_csv(out)["time"][-1] < STOP     # it ran until the change


def test_omsimulator_runs_consecutively_and_matches_fmpy(fmu_path, oms, reference, tmp_path):
    for k in range(RUNS[engine_of(fmu_path)]):
        proc = hosts.omsimulator(oms, [fmu_path, "--mode=cs", f"--stopTime={STOP}", "--stepSize=0.1",
                                       "--resultFile=out.mat"], tmp_path)
        assert proc.returncode == 0, f"run {k}: {hosts.describe(proc)}"
        assert "error" not in proc.stdout + proc.stderr, hosts.describe(proc)
        cols = hosts.read_oms_mat(tmp_path / "out.mat")
        assert cols["time"][-1] == pytest.approx(STOP)
        assert_matches(cols, reference, cols["time"])



# OMSimulator's Lua models pass their tolerance (default 1e-4) to fmi2SetupExperiment; the
# FMU takes it as its rtol, so the script sets fmpy's (the default experiment's 1e-10).
LUA = """
oms_newModel("m")
oms_addSystem("m.root", 1)
oms_addSubModel("m.root.cs", "{fmu}")
oms_setStopTime("m", {stop})
oms_setFixedStepSize("m.root", 0.1)
oms_setTolerance("m", 1e-10)
{before}
oms_instantiate("m")
status = oms_initialize("m")
print("initialize", status)
{after}
oms_terminate("m")
oms_delete("m")
print("host still running")
"""


def test_omsimulator_reports_a_bad_parameter_by_name_and_survives(fmu_path, oms, tmp_path):
    proc = hosts.omsimulator_lua(oms, tmp_path, LUA.format(fmu=fmu_path, stop=1.0,
                                                           before='oms_setReal("m.root.cs.cable[2].AE", -5)',
                                                           after=""))
    assert proc.returncode == 0, hosts.describe(proc)
    text = proc.stdout + proc.stderr
    assert "initialize\t3" in proc.stdout and "host still running" in proc.stdout, text
    assert re.search(r"\[fmi2Error\] cs/logStatusError: fmi2ExitInitializationMode: initialisation failed: fig3: "
                     r"cable\[2\]\.AE: must be > 0, got -5(\.0)?\b", text), text


def test_omsimulator_gets_fmi2error_for_a_fixed_parameter_set_after_initialisation(fmu_path, oms, reference,
                                                                                   tmp_path):
    after = """
status = oms_setReal("m.root.cs.cable[2].AE", 123.0)
print("setReal", status)
oms_simulate("m")
print(string.format("separation %.17g", oms_getReal("m.root.cs.separation")))
"""
    proc = hosts.omsimulator_lua(oms, tmp_path, LUA.format(fmu=fmu_path, stop=STOP, before="", after=after))
    assert proc.returncode == 0, hosts.describe(proc)
    text = proc.stdout + proc.stderr
    assert "initialize\t0" in proc.stdout and "setReal\t3" in proc.stdout, text
    assert re.search(r"fmi2SetReal: cable\[2\]\.AE = 123(\.0)?: a fixed parameter cannot be changed after "
                     "initialisation", text), text
    sep = float(next(ln for ln in proc.stdout.splitlines() if ln.startswith("separation")).split()[1])
    if engine_of(fmu_path) == "python":
        # The Python slave goes on with the value it had.
        assert sep == pytest.approx(reference["separation"][-1], rel=1e-12)
    else:
        # After fmi2Error the native FMU takes no step (FMI 2.0: the instance cannot go on; the
        # Reference FMUs' state machine) and says so; the host survives, and the outputs are
        # those of the last good point.
        assert "Illegal call sequence" in text, text
        assert sep == pytest.approx(reference["separation"][0], rel=1e-12)


@pytest.mark.parametrize("preload", [False, True], ids=["plain", "libpython-preloaded"])
def test_threaded_c_host_runs_instances_at_once(fmu_path, tmp_path, preload):
    # Three instances on three threads (different dq0[4]), each as fmpy runs it alone; with
    # libpython already loaded by the host (not initialised) the layer uses that copy.
    if preload and engine_of(fmu_path) == "native":
        pytest.skip("the native FMU loads no libpython: preloading one is the Python slave's case")
    host = hosts.compile_c_host(tmp_path / "host")
    if host is None:
        pytest.skip("no C compiler to build tests/c_host/host.c")
    unzipdir = tmp_path / "fmu"
    zipfile.ZipFile(fmu_path).extractall(unzipdir)
    md = fmpy.read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    env = hosts.clean_env()
    if preload:
        env["LD_PRELOAD"] = json.loads((unzipdir / "resources" / "python.json").read_text())["libpython"]
    steps, dq = 50, 0.05
    proc = subprocess.run([str(host), str(unzipdir / "binaries" / "linux64" / "CableStation.so"), md.guid,
                           (unzipdir / "resources").as_uri(), str(steps), "3", str(vr["separation"]),
                           str(vr["dq0[4]"]), repr(dq)], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, hosts.describe(proc)
    assert "NULL-CATEGORY" not in proc.stderr
    got = {int(ln.split()[1]): float(ln.split()[2]) for ln in proc.stdout.splitlines() if ln.startswith("instance")}
    assert sorted(got) == [0, 1, 2]
    for i, sep in got.items():
        p, cols = hosts.fmpy_simulate(fmu_path, steps * 0.1, ["separation"], {"dq0[4]": i * dq})
        assert p.returncode == 0, hosts.describe(p)
        assert sep == cols["separation"][-1]
    assert len(set(got.values())) == 3


def test_cablestation_python_names_the_interpreter(fmu_path, tmp_path):
    # With the recorded Python gone, the FMU says so; CABLESTATION_PYTHON points it at another.
    if engine_of(fmu_path) == "native":
        pytest.skip("the native FMU needs no Python")
    host = hosts.compile_c_host(tmp_path / "host")
    if host is None:
        pytest.skip("no C compiler to build tests/c_host/host.c")
    unzipdir = tmp_path / "fmu"
    zipfile.ZipFile(fmu_path).extractall(unzipdir)
    info_file = unzipdir / "resources" / "python.json"
    info = json.loads(info_file.read_text())
    info.update(executable="/nonexistent/bin/python", libpython="/nonexistent/lib/libpython3.so")
    info_file.write_text(json.dumps(info))
    md = fmpy.read_model_description(str(fmu_path))
    vr = next(v.valueReference for v in md.modelVariables if v.name == "separation")
    args = [str(host), str(unzipdir / "binaries" / "linux64" / "CableStation.so"), md.guid,
            (unzipdir / "resources").as_uri(), "10", "1", str(vr)]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, env=hosts.clean_env())
    assert proc.returncode == 4, hosts.describe(proc)                 # fmi2Instantiate returned NULL
    assert "no Python for the FMU: cannot load /nonexistent/lib/libpython3.so" in proc.stderr
    assert "set CABLESTATION_PYTHON" in proc.stderr
    env = hosts.clean_env() | {"CABLESTATION_PYTHON": sys.executable}
    proc = subprocess.run(args, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, hosts.describe(proc)
    assert proc.stdout.startswith("instance 0 ")
