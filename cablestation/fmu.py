"""Build the CableStation FMU for a case and run it (fmpy).

The FMU carries a copy of the numeric core (numpy and scipy only) under a name unique to the
build, with the slave module renamed likewise: the native layer imports the slave by module
name, so two different CableStation FMUs in one process must not share names, and the FMU must
not pick up a different ``cablestation`` that the host happens to have.

pythonfmu (0.7.0) writes the model description and the FMU's Python files; its binary is then
replaced by the project's own FMI 2.0 layer, ``fmu_src/native/cablestation_fmi2.c``, compiled
here with the system's C compiler against this Python's headers. resources/python.json records
this interpreter (executable, libpython) for that layer to load.
"""

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from . import responses
from .api import Station
from .caseio import load_case
from .errors import CablestationError, CaseError

CORE_MODULES = ("__init__", "errors", "defaults", "case", "rotations", "cables", "nonlinear", "equilibrium", "linear",
                "coords", "checks", "core/__init__", "core/kernel", "core/orbit", "compiled", "propagator", "responses")
CORE_FILES = tuple(f"{m}.py" for m in CORE_MODULES) + ("core/dop853.json",)      # the kernel reads its tableau
SLAVE_CLASS = "CableStation"
NATIVE_LIBRARY = "binaries/linux64/CableStation.so"
# Capability flags (modelDescription.xml), true to fact: any step size; FMU states saved,
# restored and serialised bit for bit; no tool beyond the Python the native layer loads.
FMU_OPTIONS = dict(needsExecutionTool=False, canHandleVariableCommunicationStepSize=True,
                   canInterpolateInputs=False, canBeInstantiatedOnlyOncePerProcess=False,
                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)


class FmuBuildError(CablestationError):
    """The FMU could not be built (e.g. the native layer did not compile)."""


class FmuBuildWarning(UserWarning):
    """The FMU was built, with a limitation the warning names."""


def _fmu_src(name):
    """A file of fmu_src/: installed as cablestation.fmu_src, or beside the package in a checkout."""
    checkout = Path(__file__).resolve().parent.parent / "fmu_src" / name
    if checkout.is_file():
        return checkout
    from importlib import resources
    return Path(str(resources.files("cablestation.fmu_src").joinpath(name)))


SLAVE_SOURCE = _fmu_src("cablestation_fmu.py")
PYTHON_INFO = _fmu_src("python_info.py")
NATIVE_SOURCE = _fmu_src("native/cablestation_fmi2.c")
DEFAULT_RTOL = 1e-10

PYTHONFMU_LIMITS = (
    "pythonfmu 0.7.0's binary, whose limits are: C/C++ hosts load it only with libpython preloaded "
    "(LD_PRELOAD), it finalises Python at process exit, which crashes hosts once scipy is loaded, "
    "its fatal log messages have no category (OMSimulator aborts on them), and every Python "
    "exception is fmi2Fatal. Install a C compiler (e.g. gcc, or set CC) and the Python headers, "
    "then build again")


def case_data(case, scenario=None, rtol=DEFAULT_RTOL):
    """The FMU's start values (SI) for ``case``; dq0, dqdot0 from ``scenario`` (default: none, zeros)."""
    q0, qdot0 = Station(case).initial_conditions(scenario) if scenario is not None else (np.zeros(9), np.zeros(9))
    return {"name": case.name, "Omega": case.Omega, "tension_only": bool(case.tension_only),
            "body1.mass": case.body1.mass, "body1.inertia": np.asarray(case.body1.inertia).tolist(),
            "body2.mass": case.body2.mass, "body2.inertia": np.asarray(case.body2.inertia).tolist(),
            "a": case.a.tolist(), "b": case.b.tolist(), "AE": case.AE.tolist(), "l0": case.l0.tolist(),
            "damping": case.damping.tolist(), "dq0": q0.tolist(), "dqdot0": qdot0.tolist(), "rtol": rtol}


def python_info():
    """This interpreter as the FMU's native layer needs it (fmu_src/python_info.py)."""
    out = subprocess.run([sys.executable, "-I", str(PYTHON_INFO)], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def compile_native(out):
    """Compile the native FMI layer to ``out``; False (with a warning) if there is no C compiler.

    The library links no Python symbol (``--no-undefined``): it loads libpython itself.
    """
    cc = shlex.split(os.environ.get("CC") or "cc")
    include = Path(sysconfig.get_paths()["include"])
    headers = _fmi_headers()
    missing = None
    if not shutil.which(cc[0]):
        missing = f"no C compiler ({cc[0]!r} not found)"
    elif not (include / "Python.h").is_file():
        missing = f"no Python headers ({include / 'Python.h'} not found)"
    elif headers is None:
        missing = "no FMI 2.0 headers (fmpy's c-code/fmi2Functions.h not found)"
    if missing:
        warnings.warn(f"{missing}: the FMU falls back to {PYTHONFMU_LIMITS}", FmuBuildWarning, stacklevel=3)
        return False
    cmd = [*cc, "-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wextra", "-fvisibility=hidden",
           f"-I{include}", f"-I{headers}", str(NATIVE_SOURCE), "-o", str(out), "-Wl,--no-undefined", "-ldl",
           "-lpthread"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FmuBuildError(f"the native FMI layer did not compile ({shlex.join(cmd)}):\n{proc.stderr}")
    if proc.stderr.strip():
        warnings.warn(f"the native FMI layer compiled with warnings:\n{proc.stderr}", FmuBuildWarning, stacklevel=3)
    return True


def _fmi_headers():
    try:
        import fmpy
    except ImportError:
        return None
    folder = Path(fmpy.__file__).parent / "c-code"
    return folder if (folder / "fmi2Functions.h").is_file() else None


def build(case="fig3", out="dist/CableStation.fmu", scenario="default", rtol=DEFAULT_RTOL, with_reference=False):
    """Build CableStation.fmu for ``case`` (bundled name, path or Case); returns the FMU's path.

    ``scenario`` sets the start values of dq0, dqdot0: a scenario name, ``"default"`` (the
    case's first scenario, or zeros if it has none) or None (zeros). ``with_reference`` also
    writes the cross-check files of :func:`write_reference` for that scenario. Without a C
    compiler the FMU carries pythonfmu's binary instead of the native layer (FmuBuildWarning).
    """
    from pythonfmu import FmuBuilder

    case = load_case(case) if isinstance(case, (str, Path)) else case
    if scenario == "default":
        scenario = next(iter(case.scenarios), None)
    data = case_data(case, scenario, rtol)
    core_dir = Path(__file__).resolve().parent
    sources = [(core_dir / f).read_text() for f in CORE_FILES]
    tag = hashlib.sha1(json.dumps(data, sort_keys=True).encode() + SLAVE_SOURCE.read_bytes()
                       + NATIVE_SOURCE.read_bytes() + "".join(sources).encode()).hexdigest()[:12]
    module, core = f"cablestation_fmu_{tag}", f"cablestation_core_{tag}"
    out = Path(out)
    if out.suffix != ".fmu":
        raise FmuBuildError(f"{out}: the FMU's file name must end in .fmu")
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="cablestation_fmu_") as tmp:
        stage = Path(tmp)
        (stage / core).mkdir()
        for name, text in zip(CORE_FILES, sources, strict=True):
            (stage / core / name).parent.mkdir(parents=True, exist_ok=True)
            (stage / core / name).write_text(text)
        script = stage / f"{module}.py"
        shutil.copyfile(SLAVE_SOURCE, script)
        (stage / "case.json").write_text(json.dumps(data, indent=1))
        info = {"module": module, "class": SLAVE_CLASS, "core": core, **python_info()}
        (stage / "python.json").write_text(json.dumps(info, indent=1, ensure_ascii=False))
        shutil.copyfile(PYTHON_INFO, stage / "python_info.py")
        try:
            built = FmuBuilder.build_FMU(script, dest=stage / "pythonfmu" / "CableStation.fmu",
                                         project_files=[stage / core, stage / "case.json", stage / "python.json",
                                                        stage / "python_info.py"], **FMU_OPTIONS)
        finally:
            # pythonfmu imported the slave, and with it the core, from this stage, which is
            # about to go: an FMU run in this process must import them from its own resources
            # (else a module imported later, such as the compiled path's, is not found).
            for name in [n for n in sys.modules if n == module or n == core or n.startswith(core + ".")]:
                del sys.modules[name]
        native = stage / "CableStation.so"
        _package(Path(built), out, info, native if compile_native(native) else None)
    if with_reference:
        if scenario is None:
            raise CaseError(["--with-reference: the case has no scenario to take initial conditions from"])
        write_reference(out, case, scenario, rtol=rtol)
    return out


def _package(built, out, info, native):
    """Copy pythonfmu's FMU to ``out``: python.json with the FMU's GUID, the native layer in
    place of pythonfmu's linux64 binary (when compiled)."""
    with zipfile.ZipFile(built) as src:
        guid = ElementTree.fromstring(src.read("modelDescription.xml")).get("guid")
        names = src.namelist()
        if NATIVE_LIBRARY not in names:
            raise FmuBuildError(f"pythonfmu's FMU has no {NATIVE_LIBRARY} to replace (files: {names})")
        tmp = out.with_name(out.name + ".part")
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
            for name in names:
                if name == "resources/python.json":
                    dst.writestr(name, json.dumps(info | {"guid": guid}, indent=1, ensure_ascii=False))
                elif name == NATIVE_LIBRARY and native is not None:
                    dst.write(native, name)
                else:
                    dst.writestr(src.getinfo(name), src.read(name))
    os.replace(tmp, out)


REFERENCE_OUTPUTS = ("separation", "q[1]", "q[2]", "q[3]", "q[4]", "q[7]", "q[8]", "q[9]", "omega1[3]", "tension[1]")


def reference_input(t):
    """The torque history of the reference files: slow sinusoids about body x [N m], (n, 6)."""
    u = np.zeros((len(t), 6))
    u[:, 0] = 20.0 * np.sin(2 * np.pi * t / 60.0)
    u[:, 3] = -10.0 * np.cos(2 * np.pi * t / 45.0)
    return u


def write_reference(fmu_path, case="fig3", scenario="case1", stop_time=300.0, step=0.1, rtol=DEFAULT_RTOL):
    """Files for a compliance or cross-check run, in the FMI cross-check layout, beside the FMU:
    <Model>_ref.csv (from the library, not the FMU), <Model>_in.csv, <Model>_ref.opt, ReadMe.txt.

    The FMU's start values must be the scenario's (``build(..., scenario=scenario)``).
    """
    station = Station(case)
    fmu_path = Path(fmu_path)
    model_name = fmu_path.stem
    t = responses.time_grid(stop_time, step)
    u = reference_input(t)
    r = station.simulate(scenario, t=t, rtol=rtol, torques=u)
    columns = {"separation": r.separation, "omega1[3]": r.omega1[:, 2], "tension[1]": r.tensions[:, 0]}
    columns.update({f"q[{i + 1}]": r.q[:, i] for i in range(9)})
    folder = fmu_path.parent
    _write_csv(folder / f"{model_name}_ref.csv", t, {k: columns[k] for k in REFERENCE_OUTPUTS})
    _write_csv(folder / f"{model_name}_in.csv", t,
               {f"T{b}[{i}]": u[:, 3 * (b - 1) + i - 1] for b in (1, 2) for i in (1, 2, 3)})
    (folder / f"{model_name}_ref.opt").write_text(
        f"StartTime,0.0\nStopTime,{stop_time!r}\nStepSize,{step!r}\nRelTol,{rtol!r}\n")
    (folder / "ReadMe.txt").write_text(
        f"{model_name}.fmu: case {station.case.name}, scenario {scenario}, nonlinear mode (FMI 2.0 co-simulation).\n"
        f"{model_name}_ref.csv: reference outputs computed by the cablestation library (not by the FMU)\n"
        f"  with DOP853 at rtol {rtol}, inputs held constant over each communication step.\n"
        f"{model_name}_in.csv: the torque inputs T1[1..3], T2[1..3] [N m] at each communication point.\n"
        f"{model_name}_ref.opt: start time, stop time, communication step, relative tolerance.\n"
        "Check: simulate the FMU with these inputs and options, then compare with\n"
        "fmpy.util.validate_result(result, reference) (0 means no outliers).\n")
    return [folder / f"{model_name}{s}" for s in ("_ref.csv", "_in.csv", "_ref.opt")] + [folder / "ReadMe.txt"]


def _write_csv(path, t, columns):
    names = ["time", *columns]
    data = np.column_stack([t, *columns.values()])
    with open(path, "w") as f:
        f.write(",".join(f'"{n}"' for n in names) + "\n")
        for row in data:
            f.write(",".join(repr(float(v)) for v in row) + "\n")


def run(path, stop_time=300.0, step=0.1, outputs=None, start_values=None, input=None, start_time=0.0):
    """Run the FMU with fmpy's co-simulation master; returns (result, log messages).

    fmpy stops quietly when a step is discarded; this raises SimulationError (with the FMU's
    log) unless the run reached ``stop_time``. A failed initialisation raises it as well.
    """
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException

    from .errors import SimulationError

    log = []

    def logger(env, instance, status, category, message):
        log.append((int(status), _text(category), _text(message)))

    try:
        result = simulate_fmu(str(path), start_time=start_time, stop_time=stop_time, step_size=step,
                              output_interval=step, output=outputs, start_values=start_values or {},
                              input=input, logger=logger, debug_logging=True)
    except FMICallException as exc:
        raise SimulationError(f"{exc}; FMU log: " + " | ".join(m for _, _, m in log)) from None
    end = float(result["time"][-1])
    if end < stop_time - 1e-9 * max(1.0, abs(stop_time)):
        raise SimulationError(f"the FMU stopped at t = {end} s before {stop_time} s; FMU log: "
                              + " | ".join(m for _, _, m in log))
    return result, log


def _text(b):
    return b.decode("utf-8", "replace") if isinstance(b, bytes) else str(b)
