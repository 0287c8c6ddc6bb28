"""The native FMU: no Python at the target, in the real hosts, on Linux and (under wine) Windows.

Each host runs with every Python of the machine hidden (tests/nopython.py: a mount namespace
with empty folders over the Python installs, proved by ``python3`` failing to start inside).
The reference is the library (Station.simulate), never the FMU itself.
"""

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import hosts
import nopython
import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
pytestmark = pytest.mark.fmu

NATIVE_DIR = Path(__file__).with_name("native")
WINE_ENV = {"WINEDEBUG": "-all", "PATH": "/usr/bin:/bin"}


@pytest.fixture(scope="session")
def native_fmu(tmp_path_factory):
    from cablestation.fmu import build, engine, native

    reason = native.missing()
    if reason:
        pytest.skip(f"the native FMU cannot be built here: {reason}")
    path = build("fig3", tmp_path_factory.mktemp("native") / "CableStation.fmu", scenario="case1", engine="native")
    assert engine(path) == "native"
    return path


@pytest.fixture(scope="session")
def unzipped(native_fmu, tmp_path_factory):
    folder = tmp_path_factory.mktemp("native-unzipped")
    zipfile.ZipFile(native_fmu).extractall(folder)
    return folder


@pytest.fixture(scope="session")
def no_python():
    reason = nopython.why_not()
    if reason:
        pytest.skip(f"cannot hide Python here: {reason}")


def vrs(path, *names):
    md = fmpy.read_model_description(str(path))
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    return [by_name[n] for n in names]


def library_run(fig3, scenario, t_end, dt=0.1):
    from cablestation import Station

    r = Station(fig3).simulate(scenario, t_end=t_end, dt=dt)
    return r


# ---------------------------------------------------------------- what the binary needs
def test_the_linux_library_needs_no_python_and_no_glibc_newer_than_2_17(unzipped):
    lib = unzipped / "binaries" / "linux64" / "CableStation.so"
    for tool in ("readelf", "nm", "objdump"):
        if not shutil.which(tool):
            pytest.skip(f"{tool} is not installed (binutils)")
    needed = re.findall(r"\(NEEDED\).*\[(.+)\]", subprocess.run(["readelf", "-d", lib], capture_output=True,
                                                                  text=True, check=True).stdout)
    assert needed and set(needed) <= {"libc.so.6", "libm.so.6", "ld-linux-x86-64.so.2"}, needed
    symbols = subprocess.run(["nm", "-D", lib], capture_output=True, text=True, check=True).stdout
    assert not re.search(r"\bPy|python|numba", symbols, re.IGNORECASE), symbols
    exported = [ln.split()[-1] for ln in symbols.splitlines() if re.search(r" [TDB] ", ln)]
    assert exported and all(name.startswith("fmi2") for name in exported), exported
    versions = re.findall(r"GLIBC_(\d+)\.(\d+)", subprocess.run(["objdump", "-T", lib], capture_output=True,
                                                                 text=True, check=True).stdout)
    newest = max((int(a), int(b)) for a, b in versions)
    assert newest <= (2, 17), f"needs GLIBC_{newest[0]}.{newest[1]}"


def test_the_fmu_carries_no_python_path(unzipped):
    for f in unzipped.rglob("*"):
        if f.is_file() and f.suffix in ("", ".json", ".xml", ".txt"):
            text = f.read_text(errors="replace")
            assert "python" not in text.lower().replace("python-slave", ""), f
    assert not (unzipped / "resources" / "python.json").exists()


def test_the_fmu_file_is_small(native_fmu):
    assert native_fmu.stat().st_size <= 2_000_000, native_fmu.stat().st_size


# ---------------------------------------------------------------- hosts with no Python
def test_fmucheck_cs_and_me_run_with_every_python_hidden(native_fmu, no_python, tmp_path, fig3):
    if not hosts.FMUCHECK.is_file():
        pytest.skip(f"fmuCheck is not at {hosts.FMUCHECK}")
    for kind, step in (("cs", 0.1), ("me", 0.001)):
        out, log = tmp_path / f"{kind}.csv", tmp_path / f"{kind}.log"
        proc = nopython.run([hosts.FMUCHECK, "-k", kind, "-s", "30", "-h", repr(step), "-l", "3", "-o", out, "-e", log,
                             native_fmu], cwd=tmp_path)
        text = log.read_text() if log.exists() else ""
        assert proc.returncode == 0, f"{kind}: {hosts.describe(proc)}\n{text[-3000:]}"
        assert "0 warning(s) and error(s)" in text and "\t0 Error(s)" in text, text[-3000:]
        assert hosts.read_csv(out)["time"][-1] == pytest.approx(30.0), kind
    cols = hosts.read_csv(tmp_path / "cs.csv")
    r = library_run(fig3, "case1", 30.0)
    assert cols["time"][-1] == pytest.approx(30.0)
    assert np.abs(cols["separation"] - np.interp(cols["time"], r.t, r.separation)).max() <= 1e-9


def test_omsimulator_cli_and_lua_run_with_every_python_hidden(native_fmu, no_python, tmp_path, fig3):
    exe = hosts.unpack_omsimulator(tmp_path / "oms")
    if exe is None:
        pytest.skip(f"OMSimulator's archive is not at {hosts.OMS_ARCHIVE}")
    proc = nopython.run([exe, native_fmu, "--mode=cs", "--stopTime=30", "--stepSize=0.1", "--resultFile=out.mat"],
                        cwd=tmp_path)
    assert proc.returncode == 0, hosts.describe(proc)
    assert "error" not in (proc.stdout + proc.stderr).lower(), hosts.describe(proc)
    cols = hosts.read_oms_mat(tmp_path / "out.mat")
    r = library_run(fig3, "case1", 30.0)
    assert np.abs(cols["separation"] - np.interp(cols["time"], r.t, r.separation)).max() <= 1e-9
    script = tmp_path / "run.lua"
    script.write_text(f"""
oms_newModel("m")
oms_addSystem("m.root", 1)
oms_addSubModel("m.root.cs", "{native_fmu}")
oms_setStopTime("m", 10)
oms_setFixedStepSize("m.root", 0.1)
oms_setTolerance("m", 1e-10)
oms_instantiate("m")
print("initialize", oms_initialize("m"))
print("simulate", oms_simulate("m"))
print("separation", string.format("%.17g", oms_getReal("m.root.cs.separation")))
oms_terminate("m")
oms_delete("m")
""")
    proc = nopython.run([exe, script], cwd=tmp_path)
    assert proc.returncode == 0, hosts.describe(proc)
    assert "initialize\t0" in proc.stdout and "simulate\t0" in proc.stdout, hosts.describe(proc)
    sep = float(next(ln for ln in proc.stdout.splitlines() if ln.startswith("separation")).split()[1])
    assert abs(sep - np.interp(10.0, r.t, r.separation)) <= 1e-9


def test_a_threaded_c_host_runs_four_instances_with_every_python_hidden(native_fmu, unzipped, no_python, tmp_path):
    host = hosts.compile_c_host(tmp_path / "host")
    if host is None:
        pytest.skip("no C compiler to build tests/c_host/host.c")
    md = fmpy.read_model_description(str(native_fmu))
    sep, dq4 = vrs(native_fmu, "separation", "dq0[4]")
    steps, dq = 50, 0.05
    proc = nopython.run([host, unzipped / "binaries" / "linux64" / "CableStation.so", md.guid,
                         (unzipped / "resources").as_uri(), str(steps), "4", str(sep), str(dq4), repr(dq)])
    assert proc.returncode == 0, hosts.describe(proc)
    got = {int(ln.split()[1]): float(ln.split()[2]) for ln in proc.stdout.splitlines() if ln.startswith("instance")}
    assert sorted(got) == [0, 1, 2, 3]
    for i, value in got.items():         # each as fmpy runs it alone
        res = fmpy.simulate_fmu(str(native_fmu), stop_time=steps * 0.1, step_size=0.1, output=["separation"],
                                start_values={"dq0[4]": i * dq})
        assert value == res["separation"][-1]
    assert len(set(got.values())) == 4


# ---------------------------------------------------------------- the library's answers
@pytest.mark.parametrize("scenario", ["case1", "case2"])
def test_the_native_fmu_equals_the_library_over_300_s(native_fmu, fig3, scenario):
    from cablestation.fmu import case_data

    data = case_data(fig3, scenario)
    start = {f"dq0[{i + 1}]": v for i, v in enumerate(data["dq0"])} | {
        f"dqdot0[{i + 1}]": v for i, v in enumerate(data["dqdot0"])}
    res = fmpy.simulate_fmu(str(native_fmu), stop_time=300.0, step_size=0.1, output_interval=0.1,
                            output=["separation", "q[1]", "q[8]", "tension[1]"], start_values=start)
    r = library_run(fig3, scenario, 300.0)
    assert len(res["time"]) == len(r.t)
    assert np.abs(res["separation"] - r.separation).max() <= 1e-9
    assert np.abs(res["q[1]"] - r.q[:, 0]).max() <= 1e-9
    assert np.abs(res["q[8]"] - r.q[:, 7]).max() <= 1e-9


# ---------------------------------------------------------------- Windows, under wine
def test_the_win64_dll_runs_under_wine_with_the_linux_digits(native_fmu, unzipped, tmp_path):
    dll = unzipped / "binaries" / "win64" / "CableStation.dll"
    mingw, wine = shutil.which("x86_64-w64-mingw32-gcc"), shutil.which("wine") or shutil.which("wine64")
    if not dll.is_file():
        pytest.skip("the FMU carries no win64 binary (the build had no MinGW-w64)")
    if not mingw or not wine:
        pytest.skip("no x86_64-w64-mingw32-gcc or wine to run the win64 binary")
    imports = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", dll], capture_output=True, text=True).stdout
    assert set(re.findall(r"DLL Name: (\S+)", imports)) <= {"KERNEL32.dll", "msvcrt.dll"}, imports
    cc = shutil.which("cc")
    exe_linux, exe_win = tmp_path / "run_cs", tmp_path / "run_cs.exe"
    subprocess.run([cc, "-O1", "-o", exe_linux, NATIVE_DIR / "run_cs.c", "-ldl"], check=True)
    subprocess.run([mingw, "-O1", "-o", exe_win, NATIVE_DIR / "run_cs.c", "-static"], check=True)
    md = fmpy.read_model_description(str(native_fmu))
    outs = ",".join(map(str, vrs(native_fmu, "separation", "q[1]", "q[8]", "tension[1]")))
    uri = (unzipped / "resources").as_uri()
    linux = subprocess.run([exe_linux, unzipped / "binaries" / "linux64" / "CableStation.so", md.guid, uri, "30",
                            "0.1", outs], capture_output=True, text=True, timeout=300)
    assert linux.returncode == 0, hosts.describe(linux)
    shutil.copy(dll, tmp_path / "CableStation.dll")
    env = WINE_ENV | {"WINEPREFIX": str(tmp_path / "wineprefix"), "HOME": str(tmp_path)}
    win = subprocess.run([wine, exe_win, "CableStation.dll", md.guid, uri, "30", "0.1", outs], capture_output=True,
                         text=True, timeout=600, cwd=tmp_path, env=env)
    assert win.returncode == 0, hosts.describe(win)
    a = np.array([[float(x) for x in ln.split()] for ln in linux.stdout.splitlines()])
    b = np.array([[float(x) for x in ln.split()] for ln in win.stdout.replace("\r", "").splitlines()])
    assert a.shape == b.shape == (301, 5)
    assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max()


# ---------------------------------------------------------------- the FMI layer on the real core
def test_outputs_are_readable_before_initialisation_ends(native_fmu):
    # OMSimulator reads connected outputs in initialisation mode: they are the start values'
    # (the values at t = 0 after initialisation), never NaN
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(native_fmu))
    names = ["separation", "q[1]", "qdot[4]", "tension[1]", "energy", "H[3]", "eq.separation", "K[4,4]"]
    refs = vrs(native_fmu, *names)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(native_fmu)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="early")
    fmu.instantiate()
    instantiated = fmu.getReal(refs)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    in_init = fmu.getReal(refs)
    fmu.exitInitializationMode()
    after = fmu.getReal(refs)
    fmu.terminate()
    fmu.freeInstance()
    assert np.all(np.isfinite(instantiated)) and instantiated == in_init == after


# ---------------------------------------------------------------- the orbit (docs/orbit.md)
LEO = {"orbit.rate": 0.00113, "orbit.tilt": np.radians(30.0), "orbit.anomaly": 0.25}   # 400 km, tilted 30 deg


def test_the_native_fmu_carries_the_orbit_as_the_library_does(native_fmu, fig3):
    import dataclasses

    from cablestation import Station
    from cablestation.case import Orbit

    outputs = ["separation", "jacobi", "spin_axis[1]", "spin_axis[2]", "spin_axis[3]", "energy"]
    res = fmpy.simulate_fmu(str(native_fmu), stop_time=600.0, step_size=1.0, output_interval=1.0, output=outputs,
                            start_values=LEO)
    orbit = Orbit(LEO["orbit.rate"], LEO["orbit.tilt"], LEO["orbit.anomaly"])
    r = Station(dataclasses.replace(fig3, orbit=orbit)).simulate("case1", t_end=600.0, dt=1.0)
    assert np.abs(res["separation"] - r.separation).max() <= 1e-9
    assert np.abs(res["jacobi"] - r.jacobi).max() <= 1e-12 * np.abs(r.jacobi).max()
    for i in range(3):
        assert np.abs(res[f"spin_axis[{i + 1}]"] - r.spin_axis[:, i]).max() <= 1e-12
    J = res["jacobi"]
    assert np.abs(J - J[0]).max() <= 1e-9 * abs(J[0])              # the Jacobi integral holds ...
    assert np.abs(res["energy"] - res["energy"][0]).max() > 1e3 * np.abs(J - J[0]).max()   # ... the energy does not


def test_an_orbit_the_fmu_cannot_run_is_refused_with_its_reason(native_fmu):
    log = []
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        fmpy.simulate_fmu(str(native_fmu), stop_time=1.0, start_values={"orbit.rate": -0.001},
                          logger=lambda *a: log.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])),
                          debug_logging=True)
    assert any("orbit.rate: must be an angular rate >= 0 (0: no orbit), got -0.001" in m for m in log), log
    log.clear()
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        fmpy.simulate_fmu(str(native_fmu), stop_time=1.0, start_values=LEO | {"linear": True},
                          logger=lambda *a: log.append(a[-1].decode() if isinstance(a[-1], bytes) else str(a[-1])),
                          debug_logging=True)
    assert any("linear: the linear model is the orbit-free system's" in m for m in log), log


def test_a_massless_builds_cable_masses_are_lumped_into_the_bodies(native_fmu, fig3):
    """cable[k].mass on an FMU built with massless cables (one segment each): the cables' halves go
    into the bodies at initialisation, as case.lump does with one segment (docs/cables.md)."""
    import dataclasses

    from fmpy.fmi2 import FMU2Slave

    from cablestation import Station

    mass = np.array([300.0, 100.0, 0.0, 50.0])
    case = dataclasses.replace(fig3, cable_mass=mass, segments=np.ones(4, int), declared=None)
    st = Station(case)
    e, lm = st.equilibrium, st.linear
    assert case.body1.mass == fig3.body1.mass + mass.sum() / 2
    md = fmpy.read_model_description(str(native_fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    names = [f"eq.{v}[{i + 1}]" for v in ("phi", "R", "theta") for i in range(3)] + [
        f"eq.tension[{k + 1}]" for k in range(4)] + [f"{m}[{i + 1},{j + 1}]" for m in "MCK" for i in range(9)
                                                     for j in range(9)]
    unzipped = fmpy.extract(str(native_fmu))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="lumped")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr[f"cable[{k + 1}].mass"] for k in range(4)], list(mass))
    fmu.exitInitializationMode()
    got = np.array(fmu.getReal([vr[n] for n in names]))
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    assert np.abs(got[0:9] - e.p).max() <= 1e-9 * e.separation
    assert np.abs(got[9:13] - e.tensions).max() <= 1e-9 * e.tensions.max()
    for got_m, want in zip(got[13:].reshape(3, 9, 9), (lm.M, lm.C, lm.K), strict=True):
        assert np.abs(got_m - want).max() <= 1e-9 * np.abs(want).max()
    assert abs(got[13] - case.body1.inertia[0, 0]) <= 1e-12 * case.body1.inertia[0, 0]   # M's I1 is the lumped one
