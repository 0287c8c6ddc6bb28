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

import functools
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

import numpy as np

from .. import __version__ as VERSION
from .. import compiled
from ..errors import FmuBuildError, FmuBuildWarning
from . import variables

MODEL_IDENTIFIER = "CableStation"
GENERATION_TOOL = f"cablestation native {VERSION}"
TARGETS = {
    # FMI platform: (LLVM triple, C compiler, library suffix)
    "linux64": ("x86_64-unknown-linux-gnu", "cc", ".so"),
    "win64": ("x86_64-w64-windows-gnu", "x86_64-w64-mingw32-gcc", ".dll"),
}
NUMBA_TESTED = (0, 68)
"""The oldest numba whose IR the native build is tested with."""
GLIBC_WRAPPED = ("exp", "exp2", "log", "log2", "pow")
"""libm functions whose GLIBC_2.29 versions the Linux library replaces by their GLIBC_2.2.5 ones
(fmu_src/native/shim.c), so that it needs no glibc newer than 2.17 (manylinux2014's floor)."""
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


def fmi_headers():
    """fmpy's folder of the FMI 2.0 headers (fmi2Functions.h ...), or None."""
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
            return f"{module} is not installed (pip install 'cablestation[fmu]')"
    from importlib.metadata import version

    numba_version = tuple(int(x) for x in version("numba").split(".")[:2])
    if numba_version < NUMBA_TESTED:
        return (f"numba {version('numba')} is older than {'.'.join(map(str, NUMBA_TESTED))}, the oldest the native "
                "build is tested with")
    cc = _compiler(platform)
    if not shutil.which(cc[0]):
        return f"no C compiler for {platform} ({cc[0]!r} not found)"
    if fmi_headers() is None:
        return "no FMI 2.0 headers (fmpy's c-code/fmi2Functions.h not found)"
    probe = _probe_cxx(platform)
    if probe:
        return probe
    return None


def _probe_cxx(platform):
    """numba's runtime is C++: the C compiler must also compile C++ (gcc needs its g++ part)."""
    cc = _compiler(platform)
    if not _compiles_cxx(tuple(cc)):
        package = "g++" if platform == "linux64" else "g++-mingw-w64-x86-64"
        return f"{cc[0]} cannot compile C++ for numba's runtime (install {package})"
    return None


@functools.lru_cache(maxsize=8)
def _compiles_cxx(cc):
    """Whether the compiler command ``cc`` compiles a C++ probe (asked once per command: a build
    asks for each platform, and before it the build's notice does)."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "probe.cpp"
        src.write_text("#include <atomic>\nstd::atomic_size_t n;\nextern \"C\" int probe(void) { return (int)++n; }\n")
        proc = subprocess.run([*cc, "-x", "c++", "-c", str(src), "-o", str(Path(tmp) / "probe.o")],
                              capture_output=True, text=True)
    return proc.returncode == 0


# ---------------------------------------------------------------- the core as an object file
def core_tag():
    """What the core's IR depends on: the core's sources, numba's and llvmlite's versions, and
    the C entry around it (:func:`core_ir`)."""
    import inspect

    import llvmlite
    import numba

    return hashlib.sha256(compiled.core_path()[1].encode() + numba.__version__.encode()
                          + llvmlite.__version__.encode() + inspect.getsource(core_ir).encode()).hexdigest()[:16]


def ir_path():
    """Where the core's IR is kept once compiled."""
    return compiled.cache_dir() / f"native-{core_tag()}" / "core.ll"


def core_object(platform):
    """The compiled core as an object file for ``platform``. Its IR (minutes of numba's time) and
    each object (seconds of llvmlite's) are kept in the cache folder, the objects by the emitter's
    source too."""
    import inspect

    ir = ir_path()
    emitter = hashlib.sha256(inspect.getsource(emit).encode()).hexdigest()[:8]
    path = ir.with_name(f"core-{platform}-{emitter}.o")
    if not path.is_file():
        if not ir.is_file():
            _write(ir, core_ir().encode())
        _write(path, emit(ir.read_text(), TARGETS[platform][0]))
    return path


def _write(path, data):
    """Write ``data`` to ``path`` atomically (a concurrent build sees the old file or the new)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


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
    """An object file of ``ir`` for ``triple``, for a baseline x86-64 CPU, position independent,
    every symbol hidden from outside the library it is linked into."""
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
    unresolved = [f.name for f in module.functions if f.is_declaration and f.name.startswith(".numba.unresolved")]
    if unresolved:      # numba leaves mutual recursion to its JIT's linker: the core must have none
        raise FmuBuildError(f"the core's IR calls functions numba left unresolved (recursion?): {unresolved}")
    for value in [*module.functions, *module.global_variables]:
        if value.is_declaration:
            continue
        if value.linkage == llvm.Linkage.linkonce_odr:
            value.linkage = llvm.Linkage.external
        if value.linkage not in (llvm.Linkage.internal, llvm.Linkage.private):
            value.visibility = llvm.Visibility.hidden           # the library exports the fmi2 functions only
    module.verify()
    return machine.emit_object(module)


# ---------------------------------------------------------------- the header and the model description
def _c_string(s):
    return json.dumps(s)          # a C string literal for ASCII text (names, formats)


def printf_format(template, in_order=True):
    """A message template as a printf format: {field} -> %s, {v0}.. -> %.10g. The layer passes the
    values in order, so ``in_order`` templates (the instance's messages) must name v0, v1 ... in
    that order; the problems' values are put in their templates' order by the core
    (instance.PROBLEM_ARGS)."""
    import re

    from ..core.instance import arg_order

    order = [int(k) for k in re.findall(r"\{v(\d)\}", template)]
    if in_order and order != list(range(len(order))):
        raise FmuBuildError(f"message template {template!r}: arguments must be v0, v1, ... in order")
    if not in_order and arg_order(template)[:len(order)] != tuple(order):
        raise FmuBuildError(f"message template {template!r}: arguments beyond v0..v2")
    return re.sub(r"\{v\d\}", "%.10g", template.replace("%", "%%").replace("{field}", "%s"))


def messages():
    """The host's message table: the instance's messages, then the parameters' problems."""
    from ..core import design, instance

    return tuple(instance.MESSAGES) + tuple(design.MESSAGES)


def field_names(table, n, segments=None):
    """The name of the field at each block offset that a problem can name (None elsewhere): the
    parameter's or input's name, and the fields named as a whole (an inertia tensor, a cable, the
    cables) at the offsets of the block's ``names`` region, as case.validate names them."""
    from ..core import design, instance

    regions, size = instance.layout(n, variables.nodes_of(segments or (1,) * n))
    names = [None] * size
    for var, offset in zip(table, variables.offsets(table, n, segments), strict=True):
        if var.causality in ("parameter", "input"):
            names[offset] = var.name
    names[regions["tol"][0]] = "fmi2SetupExperiment: tolerance"
    for k in range(n):                              # structural, no FMI variable: the build's segment counts
        names[regions["design"][0] + design.D_CAB + design.DCAB * k + design.DC_SEG] = f"cable[{k + 1}].segments"
    o = regions["names"][0]                         # fields named as a whole (instance.REGIONS)
    names[o:o + 3 + n] = ["body1.inertia", "body2.inertia", *(f"cable[{k + 1}]" for k in range(n)), "cable"]
    return names


def header(case, data, guid):
    """The C header of the FMI layer for this build (the contract in fmu_src/native/fmi2.c)."""
    from ..core import instance
    from ..core.kernel import ST_T

    n, segments = len(data["l0"]), variables.segments_of(data)
    table = variables.table(n, segments)
    regions, size = instance.layout(n, variables.nodes_of(segments))
    block = variables.start_block(data)
    offsets = variables.offsets(table, n, segments)
    st = regions["st"][0]

    lines = ["/* Generated by cablestation.fmu.native for one build: do not edit. */",
             "#ifndef CS_MODEL_H", "#define CS_MODEL_H", "#include <stdint.h>",
             f"#define CS_MODEL_NAME {_c_string(case.name)}", f"#define CS_GUID {_c_string(guid)}",
             f"#define CS_MEM_SIZE {size}", f"#define CS_N_STATES {regions['y'][1]}",
             f"#define CS_N_EVENT_INDICATORS {regions['z'][1]}", f"#define CS_MEM_T {st + ST_T}",
             f"#define CS_MEM_X {regions['y'][0]}", f"#define CS_MEM_DX {regions['dx'][0]}",
             f"#define CS_MEM_Z {regions['z'][0]}", f"#define CS_MEM_TOL {regions['tol'][0]}",
             f"#define CS_MEM_MSG {instance.MSG}", f"#define CS_MEM_MSG_ARGS {instance.MSG_ARGS}",
             f"#define CS_MEM_NPROBLEMS {instance.H_NPROBLEMS}", f"#define CS_MEM_PROBLEMS {regions['problems'][0]}",
             f"#define CS_MAX_PROBLEMS {instance.MAX_PROBLEMS}", f"#define CS_MEM_FRESH {instance.H_FRESH}",
             f"#define CS_MEM_INITIALIZED {instance.H_INITIALIZED}",
             "enum { CS_REAL = 0, CS_BOOLEAN = 1 };",
             "typedef struct { unsigned int vr; int offset; char causality; char variability; const char *name; }"
             " cs_variable;"]
    for kind in ("Real", "Boolean"):
        rows = [f"    {{{v.vr}, {o}, '{_causality(v)}', '{v.variability[0]}', {_c_string(v.name)}}},"
                for v, o in zip(table, offsets, strict=True) if v.type == kind]
        lines += [f"static const int CS_N_{kind.upper()}S = {len(rows)};",
                  f"static const cs_variable CS_{kind.upper()}S[] = {{", *rows, "};"]
    # the non-zero entries only (C zero-fills the rest): with heavy cables the block's work regions are large
    lines.append("static const double CS_MEM_START[CS_MEM_SIZE] = {")
    nonzero = np.flatnonzero(block)
    lines += ["    " + " ".join(f"[{i}] = {float(block[i])!r}," for i in nonzero[j:j + 6])
              for j in range(0, len(nonzero), 6)]
    lines.append("};")
    lines.append("static const char *const CS_MESSAGES[] = {")
    from ..core import design

    lines += [f"    {_c_string(printf_format(t))}," for t in instance.MESSAGES]
    lines += [f"    {_c_string(printf_format(t, in_order=False))}," for t in design.MESSAGES]
    lines += ["};", f"static const int CS_N_MESSAGES = {len(messages())};"]
    names = field_names(table, n, segments)
    lines.append("static const char *const CS_FIELD_NAMES[CS_MEM_SIZE] = {")
    lines += [f"    [{i}] = {_c_string(name)}," for i, name in enumerate(names) if name is not None]
    lines += ["};", "int64_t cs_core(int64_t op, double *mem, double arg);",
              "enum { CS_OP_INITIALIZE = 1, CS_OP_OUTPUTS = 2, CS_OP_DO_STEP = 3, CS_OP_DERIVATIVES = 4,",
              "       CS_OP_EVENT_INDICATORS = 5, CS_OP_EVENT_UPDATE = 6, CS_OP_ENTER_CONTINUOUS = 7 };",
              "enum { CS_OK = 0, CS_WARNING = 1, CS_DISCARD = 2, CS_ERROR = 3, CS_STATES_CHANGED = 16 };",
              *_nominals(case, data), "#endif", ""]
    assert (instance.OP_INITIALIZE, instance.OP_ENTER_CONTINUOUS, instance.STATES_CHANGED) == (1, 7, 16)
    return "\n".join(lines)


def _causality(var):
    return {"parameter": "p", "calculatedParameter": "c", "input": "i", "output": "o", "local": "l"}[var.causality]


def _nominals(case, data):
    """Model Exchange's nominal values of the states: the size of the motion each component
    carries about steady spin (propagator.tolerance_scale, the same scale the FMU's own
    integrator takes its absolute tolerance from; hosts such as fmpy set atol = rtol nominal)."""
    from .. import coords, propagator
    from ..api import Station

    e = Station(case).equilibrium
    y0 = coords.state_from_q(e, case.Omega, data["dq0"], data["dqdot0"])
    nominal = propagator.tolerance_scale(case, e, y0)
    return ["static const double CS_NOMINALS_DATA[CS_N_STATES] = {" + ", ".join(repr(float(x)) for x in nominal)
            + "};", "#define CS_NOMINALS CS_NOMINALS_DATA"]


def model_description(case, data, guid, stop_time, step, platforms):
    """modelDescription.xml for both interfaces, from the variable table."""
    n, segments = len(data["l0"]), variables.segments_of(data)
    table = variables.table(n, segments)
    block = variables.start_block(data)
    offsets = variables.offsets(table, n, segments)
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": case.name, "guid": guid,
        "description": "Spinning space station and counterweight joined by elastic cables: nonlinear model (paper "
                       "eqs 1-15) in the spin frame, with its equilibrium and linear model M, C, K" + (
                           f"; cables with mass as chains of {', '.join(map(str, segments))} segments (fixed at "
                           "build; docs/cables.md)" if variables.nodes_of(segments) else ""),
        "generationTool": GENERATION_TOOL, "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(n + variables.nodes_of(segments))})
    common = {"modelIdentifier": MODEL_IDENTIFIER, "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
              "canNotUseMemoryManagementFunctions": "true", "canBeInstantiatedOnlyOncePerProcess": "false"}
    SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true"})
    SubElement(root, "CoSimulation", {**common, "canHandleVariableCommunicationStepSize": "true",
                                      "canInterpolateInputs": "false", "needsExecutionTool": "false"})
    units = SubElement(root, "UnitDefinitions")
    for name in sorted({v.unit for v in table if v.unit}):
        u = SubElement(units, "Unit", {"name": name})
        kg, m, s, rad = variables.UNITS[name]
        SubElement(u, "BaseUnit", {k: str(e) for k, e in (("kg", kg), ("m", m), ("s", s), ("rad", rad)) if e})
    cats = SubElement(root, "LogCategories")
    for name, text in LOG_CATEGORIES.items():
        SubElement(cats, "Category", {"name": name, "description": text})
    SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(float(stop_time)),
                                           "tolerance": repr(float(data["rtol"])), "stepSize": repr(float(step))})
    mv = SubElement(root, "ModelVariables")
    index = {}
    for i, (v, o) in enumerate(zip(table, offsets, strict=True), start=1):
        index[v.name] = i
        attrs = {"name": v.name, "valueReference": str(v.vr), "description": v.description,
                 "causality": v.causality, "variability": v.variability}
        if v.initial:
            attrs["initial"] = v.initial
        sv = SubElement(mv, "ScalarVariable", attrs)
        typ = {}
        if v.unit and v.type == "Real":
            typ["unit"] = v.unit
        if v.derivative_of:
            typ["derivative"] = str(index[v.derivative_of])
        if v.causality in ("parameter", "input"):
            typ["start"] = (("true" if block[o] != 0.0 else "false") if v.type == "Boolean" else repr(float(block[o])))
        SubElement(sv, v.type, typ)
    ms = SubElement(root, "ModelStructure")
    outs = SubElement(ms, "Outputs")
    for v in table:
        if v.causality == "output":
            SubElement(outs, "Unknown", {"index": str(index[v.name])})
    ders = SubElement(ms, "Derivatives")
    for v in table:
        if v.derivative_of:
            SubElement(ders, "Unknown", {"index": str(index[v.name])})
    init = SubElement(ms, "InitialUnknowns")
    for v in table:
        state = v.causality == "local" and v.variability == "continuous"          # the states and derivatives
        if v.causality in ("output", "calculatedParameter") or state:
            SubElement(init, "Unknown", {"index": str(index[v.name])})
    ElementTree.indent(root)
    return ElementTree.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def link(platform, header_text, out):
    """Link the native library for ``platform`` at ``out``: the core's object, numba's runtime,
    the shim and the FMI layer compiled against ``header_text``."""
    import numba

    cc = _compiler(platform)
    nrt = _nrt_source()
    numba_dir = Path(numba.__file__).parent
    headers = fmi_headers()
    with tempfile.TemporaryDirectory(prefix="cablestation_link_") as tmp:
        tmp = Path(tmp)
        (tmp / "cs_model.h").write_text(header_text)
        objects = []

        def compile_(src, flags, lang="c"):
            obj = tmp / f"{Path(src).stem}.o"
            cmd = [*cc, "-x", lang, "-c", "-O2", *flags, str(src), "-o", str(obj)]
            proc = subprocess.run(cmd, capture_output=True, text=True)
            if proc.returncode != 0:
                raise FmuBuildError(f"the native FMU did not compile ({shlex.join(cmd)}):\n{proc.stderr}")
            objects.append(obj)

        pic = ["-fPIC"] if platform == "linux64" else []
        hidden = ["-fvisibility=hidden"] if platform == "linux64" else []
        compile_(nrt, [*pic, *hidden, "-fno-exceptions", "-fno-rtti", "-w", f"-I{numba_dir}",
                       f"-I{numba_dir / 'core' / 'runtime'}"], "c++")
        compat = ["-DCS_GLIBC_COMPAT"] if platform == "linux64" else []
        compile_(_src("shim.c"), [*pic, *hidden, *compat, "-std=c11", "-Wall", "-Wextra"])
        compile_(_src("fmi2.c"), [*pic, *hidden, "-std=c11", "-Wall", "-Wextra", f"-I{tmp}", f"-I{headers}"])
        libs = ["-lm"]
        if platform == "linux64":
            flags = ["-shared", "-Wl,--no-undefined", "-Wl,-z,noexecstack", "-static-libgcc",
                     *(f"-Wl,--wrap={name}" for name in GLIBC_WRAPPED)]
        else:
            flags = ["-shared", "-static", "-static-libgcc"]
        cmd = [*cc, *flags, *map(str, objects), str(core_object(platform)), "-o", str(out), *libs]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise FmuBuildError(f"the native FMU did not link ({shlex.join(cmd)}):\n{proc.stderr}")
    return out


def build(case, data, out, stop_time, step):
    """Build the native FMU at ``out`` (linux64, and win64 where MinGW-w64 is installed)."""
    import warnings

    guid = "{" + hashlib.sha256(json.dumps(data, sort_keys=True).encode() + core_tag().encode()
                                + _src("fmi2.c").read_bytes()).hexdigest()[:32] + "}"
    platforms = ["linux64"]
    win = missing("win64")
    if win is None:
        platforms.append("win64")
    else:
        warnings.warn(f"the FMU carries no win64 binary: {win}", FmuBuildWarning, stacklevel=3)
    text = header(case, data, guid)
    with tempfile.TemporaryDirectory(prefix="cablestation_fmu_") as tmp:
        tmp = Path(tmp)
        libs = {}
        for platform in platforms:
            lib = tmp / f"{MODEL_IDENTIFIER}-{platform}{TARGETS[platform][2]}"
            libs[platform] = link(platform, text, lib)
        xml = model_description(case, data, guid, stop_time, step, platforms)
        part = out.with_name(out.name + ".part")
        with zipfile.ZipFile(part, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            for platform, lib in libs.items():
                z.write(lib, f"binaries/{platform}/{MODEL_IDENTIFIER}{TARGETS[platform][2]}")
            z.writestr("resources/case.json", json.dumps(data, indent=1))
        os.replace(part, out)
    return out
