"""The fallback FMU: a Python slave (pythonfmu), built where the native FMU cannot be (no
numba, or no C/C++ compiler at build time). It needs Python with numpy and scipy at the target.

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

from ..errors import FmuBuildError, FmuBuildWarning
from .native import fmi_headers

CORE_MODULES = ("__init__", "errors", "defaults", "case", "rotations", "cables", "chains", "nonlinear", "equilibrium",
                "linear", "coords", "checks", "compiled", "propagator", "responses")
# ... and the whole compiled core (the kernel reads its tableau from beside it)
CORE_FILES = tuple(f"{m}.py" for m in CORE_MODULES) + tuple(
    f"core/{f.name}" for f in sorted((Path(__file__).resolve().parents[1] / "core").iterdir())
    if f.suffix == ".py" or f.name == "dop853.json")
SLAVE_CLASS = "CableStation"
NATIVE_LIBRARY = "binaries/linux64/CableStation.so"
# Capability flags (modelDescription.xml), true to fact: any step size; FMU states saved,
# restored and serialised bit for bit; no tool beyond the Python the native layer loads.
FMU_OPTIONS = dict(needsExecutionTool=False, canHandleVariableCommunicationStepSize=True,
                   canInterpolateInputs=False, canBeInstantiatedOnlyOncePerProcess=False,
                   canGetAndSetFMUstate=True, canSerializeFMUstate=True)


def _fmu_src(name):
    """A file of fmu_src/: installed as cablestation.fmu_src, or beside the package in a checkout."""
    checkout = Path(__file__).resolve().parents[2] / "fmu_src" / name
    if checkout.is_file():
        return checkout
    from importlib import resources
    return Path(str(resources.files("cablestation.fmu_src").joinpath(name)))


SLAVE_SOURCE = _fmu_src("cablestation_fmu.py")
PYTHON_INFO = _fmu_src("python_info.py")
NATIVE_SOURCE = _fmu_src("native/cablestation_fmi2.c")

PYTHONFMU_LIMITS = (
    "pythonfmu 0.7.0's binary, whose limits are: C/C++ hosts load it only with libpython preloaded "
    "(LD_PRELOAD), it finalises Python at process exit, which crashes hosts once scipy is loaded, "
    "its fatal log messages have no category (OMSimulator aborts on them), and every Python "
    "exception is fmi2Fatal. Install a C compiler (e.g. gcc, or set CC) and the Python headers, "
    "then build again")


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
    headers = fmi_headers()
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


def build(data, out):
    """Build the Python-slave FMU with the start values ``data`` (:func:`cablestation.fmu.case_data`)
    at ``out``. Without a C compiler the FMU carries pythonfmu's binary instead of the Python-loading
    FMI layer (FmuBuildWarning)."""
    from pythonfmu import FmuBuilder

    if data.get("orbit", [0.0])[0] != 0.0:
        raise FmuBuildError("orbit: the Python-slave FMU has no orbit (its slave predates it); build the native FMU "
                            "(numba and a C compiler), which carries the gravity gradient")
    core_dir = Path(__file__).resolve().parents[1]
    sources = [(core_dir / f).read_text() for f in CORE_FILES]
    tag = hashlib.sha1(json.dumps(data, sort_keys=True).encode() + SLAVE_SOURCE.read_bytes()
                       + NATIVE_SOURCE.read_bytes() + "".join(sources).encode()).hexdigest()[:12]
    module, core = f"cablestation_fmu_{tag}", f"cablestation_core_{tag}"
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


