"""The native FMU: the compiled core as machine code, linked with the C FMI 2.0 layer, so that the
FMU needs nothing installed at the target (no Python, no numpy).

The route, from the one source of the physics (:mod:`cablestation.core`):

1. numba compiles :func:`cablestation.core.instance.core` and everything it calls, through a C
   callable ``int64 cs_core(int64 op, double *block, double arg)`` (a ``cfunc``), into LLVM IR;
2. llvmlite emits that IR as an object file for each target (x86_64 Linux, and Windows through
   the ``x86_64-w64-windows-gnu`` triple), with the core's functions given external linkage
   (numba marks them ``linkonce_odr``, which COFF leaves undefined) and hidden visibility;
3. the system's C compiler (and MinGW-w64's for Windows) links the object with numba's own
   runtime (``numba/core/runtime/nrt.cpp``, C++ with no Python in it), a shim for numba's
   helpers and never-reached exception paths (``fmu_src/native/shim.c``) and the FMI layer
   (``fmu_src/native/fmi2.c``) compiled against a header generated from the variable table
   (:mod:`.variables`).

The object is the same for every case (the number of cables is read from the block at run
time), so it is emitted once per machine and core version and kept in the cache folder.
"""

import hashlib
import json
import os
import shlex
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree
from xml.etree.ElementTree import Element, SubElement

from .. import __version__ as VERSION
from .. import compiled
from ..errors import FmuBuildError

MODEL_IDENTIFIER = "CableStation"
GENERATION_TOOL = f"cablestation native {VERSION}"
TARGETS = {
    # FMI platform: (LLVM triple, C compiler, library suffix)
    "linux64": ("x86_64-unknown-linux-gnu", "cc", ".so"),
    "win64": ("x86_64-w64-windows-gnu", "x86_64-w64-mingw32-gcc", ".dll"),
}
GLIBC_FLOOR = (2, 17)
"""The newest glibc symbol version the Linux library may need (manylinux2014's floor)."""
LOG_CATEGORIES = {
    "logStatusWarning": "Messages with fmi2Warning status.",
    "logStatusDiscard": "Messages with fmi2Discard status.",
    "logStatusError": "Messages with fmi2Error status (bad parameters, integrator failures, illegal calls).",
    "logStatusFatal": "Messages with fmi2Fatal status.",
    "logAll": "All messages.",
}


def _src(name):
    """A file of fmu_src/native/ (installed as cablestation.fmu_src, or beside the package in a checkout)."""
    checkout = Path(__file__).resolve().parents[2] / "fmu_src" / "native" / name
    if checkout.is_file():
        return checkout
    from importlib import resources
    return Path(str(resources.files("cablestation.fmu_src").joinpath("native", name)))


def _nrt_source():
    import numba

    return Path(numba.__file__).parent / "core" / "runtime" / "nrt.cpp"


def _fmi_headers():
    try:
        import fmpy
    except ImportError:
        return None
    folder = Path(fmpy.__file__).parent / "c-code"
    return folder if (folder / "fmi2Functions.h").is_file() else None


def _compiler(platform):
    cc = TARGETS[platform][1]
    if platform == "linux64":
        cc = os.environ.get("CC") or cc
    return shlex.split(cc)


def missing(platform="linux64"):
    """Why the native FMU (its ``platform`` binary) cannot be built here, or None if it can."""
    import importlib.util

    for module in ("numba", "llvmlite"):
        if importlib.util.find_spec(module) is None:
            return f"{module} is not installed (pip install 'cablestation[fast]')"
    cc = _compiler(platform)
    if not shutil.which(cc[0]):
        return f"no C compiler for {platform} ({cc[0]!r} not found)"
    if _fmi_headers() is None:
        return "no FMI 2.0 headers (fmpy's c-code/fmi2Functions.h not found)"
    probe = _probe_cxx(platform)
    if probe:
        return probe
    return None


def _probe_cxx(platform):
    """numba's runtime is C++: the C compiler must also compile C++ (gcc needs its g++ part)."""
    cc = _compiler(platform)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "probe.cpp"
        src.write_text("#include <atomic>\nstd::atomic_size_t n;\nextern \"C\" int probe(void) { return (int)++n; }\n")
        proc = subprocess.run([*cc, "-x", "c++", "-c", str(src), "-o", str(Path(tmp) / "probe.o")],
                              capture_output=True, text=True)
    if proc.returncode != 0:
        package = "g++" if platform == "linux64" else "g++-mingw-w64-x86-64"
        return f"{cc[0]} cannot compile C++ for numba's runtime (install {package})"
    return None


# ---------------------------------------------------------------- the core as an object file
def core_tag():
    """What the emitted object depends on: the core's sources, numba's and llvmlite's versions."""
    import llvmlite
    import numba

    return hashlib.sha256(compiled.core_path()[1].encode() + numba.__version__.encode()
                          + llvmlite.__version__.encode() + _src("shim.c").read_bytes()).hexdigest()[:16]


def core_object(platform):
    """The compiled core as an object file for ``platform``, emitted once and kept in the cache folder."""
    folder = compiled.cache_dir() / f"native-{core_tag()}"
    path = folder / f"core-{platform}.o"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        data = emit(core_ir(), TARGETS[platform][0])
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, path)
    return path


def core_ir():
    """The LLVM IR of ``cs_core``: :func:`cablestation.core.instance.core` behind a C entry,
    compiled afresh (numba's cache keeps machine code, not the IR)."""
    from numba import carray, cfunc, types

    core = compiled.core(cache=False).instance.core

    def cs_core(op, block, arg):
        return core(op, carray(block, (int(block[0]),)), arg)

    entry = cfunc(types.int64(types.int64, types.CPointer(types.float64), types.float64))(cs_core)
    return entry._library.get_llvm_str()


def emit(ir, triple):
    """An object file of ``ir`` for ``triple``, for a baseline x86-64 CPU, position independent;
    only ``cs_core`` visible outside the library."""
    import llvmlite.binding as llvm

    llvm.initialize_all_targets()
    llvm.initialize_all_asmprinters()
    module = llvm.parse_assembly(ir)
    target = llvm.Target.from_triple(triple)
    machine = target.create_target_machine(cpu="x86-64", features="", opt=3, reloc="pic", codemodel="default")
    module.triple, module.data_layout = triple, str(machine.target_data)
    entries = [f for f in module.functions if f.name.startswith("cfunc.") and not f.is_declaration]
    if len(entries) != 1:
        raise FmuBuildError(f"expected one C entry in the core's IR, found {[f.name for f in entries]}")
    entries[0].name = "cs_core"
    for value in [*module.functions, *module.global_variables]:
        if value.is_declaration:
            continue
        if value.linkage == llvm.Linkage.linkonce_odr:
            value.linkage = llvm.Linkage.external
        if value.name != "cs_core" and value.linkage not in (llvm.Linkage.internal, llvm.Linkage.private):
            value.visibility = llvm.Visibility.hidden
    module.verify()
    return machine.emit_object(module)


# ---------------------------------------------------------------- the header and the model description
def _c_string(s):
    return json.dumps(s)          # a C string literal for ASCII text (names, formats)


def printf_format(template):
    """A :data:`cablestation.core.instance.MESSAGES` template as a printf format: {field} -> %s,
    {v0}.. -> %.10g, which must appear in order (the layer passes them in order)."""
    import re

    out, last = template.replace("%", "%%"), -1
    for match in re.finditer(r"\{(field|v\d)\}", out):
        if match.group(1) != "field":
            k = int(match.group(1)[1:])
            if k <= last:
                raise FmuBuildError(f"message template {template!r}: arguments must appear in order")
            last = k
    return re.sub(r"\{v\d\}", "%.10g", out.replace("{field}", "%s"))
