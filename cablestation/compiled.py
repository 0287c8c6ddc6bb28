"""The compiled path: :mod:`cablestation.core.kernel` compiled by numba (the ``fast`` extra).

numba caches compiled code keyed by the path of the source file. A copy of the core that an FMU
extracts into a fresh temporary folder on each run would compile again every time, so the kernel
source is copied to a stable path named by its hash, in the user's cache directory
(``$CABLESTATION_CACHE_DIR``, else ``$XDG_CACHE_HOME/cablestation``, else
``~/.cache/cablestation``), imported from there, and compiled at most once per machine and
kernel version, whichever copy of the package asks for it.

Loading numba's cache still costs a process about 0.6 s (importing numba, 0.3 s, and setting up
its compiler's context, which imports scipy.linalg, 0.3 s), more than a whole 3000 s run. So the
propagator's loop, :func:`kernel`'s ``sample``, is also compiled ahead of time into a Python
extension module (numba's ``pycc``, from the same code: the results are equal to the bit),
built once per machine, kernel and numba version beside numba's cache (10-50 s, in the first
process that needs it, which also compiles the kernel), and imported from there without numba
(:func:`sampler`, 0.03 s). Building needs a C compiler and setuptools; where it fails, the
reason is kept in ``aot-<tag>/failed`` and that process and those after it use numba's cache.
"""

import hashlib
import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path

from .defaults import cache_dir

TABLEAU = "dop853.json"          # the kernel's coefficients, read from beside its source
_HERE = Path(__file__).resolve().parent
# Read when this module is imported (the propagator imports it): a copy of the core in an FMU
# extraction that the host deletes after a run stays in sys.modules, and a later instance in
# the same process compiles from these bytes instead of missing files (the numpy path, silently).
CORE_SOURCES = {f.name: f.read_bytes() for f in sorted((_HERE / "core").iterdir())
                if f.suffix == ".py" or f.name == TABLEAU}
KERNEL_SOURCE, TABLEAU_SOURCE = CORE_SOURCES["kernel.py"], CORE_SOURCES[TABLEAU]
_CORES = {}
_SAMPLER = None
SAMPLE_SIGNATURE = ("UniTuple(i8, 2)(f8[::1], i8, f8[:, ::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[:, ::1], "
                    "f8[:, ::1], f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[::1], f8, f8[::1], "
                    "f8[::1], b1)")
"""numba's type of kernel.sample as the propagator calls it (C-contiguous arrays)."""


def kernel():
    """The kernel module with its primitives bound to the compiled RHS; raises ImportError
    without numba."""
    return core().kernel


def core_path():
    """Where the core's sources are copied: cache_dir()/compiled-<hash>/, the hash covering every
    source of the core and numba's version (numba's cache does not notice a change in a
    function that a cached one calls, nor in its module's name, so a change gives a new folder)."""
    import numba

    digest = hashlib.sha256(numba.__version__.encode())
    for name, data in CORE_SOURCES.items():
        digest.update(name.encode() + b"\0" + data)
    tag = digest.hexdigest()[:16]
    return cache_dir() / f"compiled-{tag}", tag


def core(cache=True):
    """The compiled core: every module of :mod:`cablestation.core`, copied to :func:`core_path`
    and imported there as the package ``cablestation_compiled_<hash>``, with each of its functions
    compiled by numba (lazily, on first call) and every call between them bound to the compiled
    copies. The kernel's primitives are bound to the compiled path's (``rhs = rhs_numba`` ...).
    ``cache=False`` gives a separate copy compiled afresh, whose LLVM IR is complete (numba's
    cache keeps machine code only): the native build's. Returns a namespace of the modules;
    raises ImportError without numba."""
    if cache not in _CORES:
        _CORES[cache] = _load_core(cache)
    return _CORES[cache]


def _load_core(cache):
    import types

    import numba

    folder, tag = core_path()
    for name, data in CORE_SOURCES.items():
        target = folder / name
        if not target.is_file() or target.read_bytes() != data:
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(data)
            os.replace(tmp, target)    # atomic: a concurrent process sees the old file or the new
    # not cablestation_core_<tag>: that is the name a Python-slave FMU gives the core it carries
    package = f"cablestation_compiled_{tag}" + ("" if cache else "_fresh")
    if package not in sys.modules:
        pkg = types.ModuleType(package)
        pkg.__path__, pkg.__package__ = [str(folder)], package
        sys.modules[package] = pkg
    names = [n[:-3] for n in CORE_SOURCES if n.endswith(".py") and n != "__init__.py"]
    mods = {n: importlib.import_module(f"{package}.{n}") for n in names}
    k = mods["kernel"]
    if getattr(k, "_compiled", False):
        return types.SimpleNamespace(**mods)
    k.rhs, k.gaps = k.rhs_numba, k.gaps_numba
    k.combo, k.sumsq, k.dense_fill = k.combo_loop, k.sumsq_loop, k.dense_fill_loop
    jit = numba.njit(cache=cache)
    inline = numba.njit(cache=cache, inline="always")   # small helpers: no call (and no array passing) per use
    compiled, by_name = {}, {}
    for name, mod in mods.items():
        for attr, f in vars(mod).items():
            if isinstance(f, types.FunctionType) and f.__module__ == mod.__name__:
                if f not in compiled:
                    compiled[f] = (inline if attr in getattr(mod, "INLINE", ()) else jit)(f)
                by_name[name, attr] = compiled[f]
    for mod in mods.values():
        for attr, f in list(vars(mod).items()):
            if isinstance(f, types.FunctionType):
                if f in compiled:
                    setattr(mod, attr, compiled[f])
                elif f.__module__.startswith("cablestation.core."):     # an absolute import of a sibling
                    setattr(mod, attr, by_name[f.__module__.rsplit(".", 1)[1], f.__name__])
                elif f.__module__.startswith(package + "."):
                    # the kernel's numpy-path primitives (rhs, gaps, combo, sumsq, dense_fill) are
                    # rebound above; a sibling must call their compiled statements by name
                    raise ImportError(f"{mod.__name__}.{attr}: {f.__module__}.{f.__name__} has no compiled "
                                      "statement (import its *_numba or *_loop form)")
    k._compiled = True
    return types.SimpleNamespace(**mods)


def sampler():
    """kernel.sample compiled: the ahead-of-time module if it is built (or can be built now),
    else the numba-compiled function of :func:`kernel`; raises ImportError without numba."""
    global _SAMPLER
    if _SAMPLER is None:
        path = aot_path()
        if not path.is_file() and not (path.parent / "failed").is_file():
            _build_aot(path)
        _SAMPLER = _load_aot(path) if path.is_file() else kernel().sample
    return _SAMPLER


def aot_path():
    """cache_dir()/aot-<tag>/cablestation_aot_<tag><extension suffix>, the tag hashing the core's
    sources (the kernel, its tableau, compiled in as constants, and the siblings it calls, such
    as orbit.py), numba's version file (read, not imported: finding the module must not import
    numba) and Python's version; raises ImportError without numba."""
    spec = importlib.util.find_spec("numba")
    if spec is None or not spec.origin:
        raise ImportError("numba is not installed")
    version = (Path(spec.origin).parent / "_version.py").read_bytes()
    sources = b"".join(name.encode() + b"\0" + data for name, data in CORE_SOURCES.items())
    tag = hashlib.sha256(sources + version + sys.version.encode()).hexdigest()[:16]
    # the interpreter's own extension suffix: sysconfig's EXT_SUFFIX is None in an interpreter
    # embedded by a C host (fmuCheck, OMSimulator), which then built for a name ending in "None"
    return cache_dir() / f"aot-{tag}" / f"cablestation_aot_{tag}{importlib.machinery.EXTENSION_SUFFIXES[0]}"


def _load_aot(path):
    name = path.name.split(".")[0]
    if name not in sys.modules:
        loader = importlib.machinery.ExtensionFileLoader(name, str(path))
        spec = importlib.util.spec_from_file_location(name, path, loader=loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
        sys.modules[name] = mod
    return sys.modules[name].sample


def _build_aot(path):
    """Compile kernel.sample into the extension module at ``path`` (built in a folder of its own,
    then moved into place, so that a concurrent process sees no half-written file). A build that
    fails is recorded in ``failed`` with its reason, and numba's cache is used instead."""
    import shutil
    import tempfile
    import warnings

    k = kernel()
    path.parent.mkdir(parents=True, exist_ok=True)
    build = Path(tempfile.mkdtemp(prefix="build-", dir=path.parent))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # pycc is "pending deprecation"; it is numba's AOT route today
            from numba.pycc import CC
            cc = CC(path.name.split(".")[0])
            cc.output_dir = str(build)
            cc.verbose = False
            cc.export("sample", SAMPLE_SIGNATURE)(k.sample.py_func)
            cc.compile()
        os.replace(build / path.name, path)
    except Exception as exc:  # no C compiler, no setuptools, a numba without pycc: numba's cache serves
        (path.parent / "failed").write_text(f"{type(exc).__name__}: {exc}\n")
    finally:
        shutil.rmtree(build, ignore_errors=True)


DONE, FAILED = 1, 2
"""Return codes of :func:`advance_function`'s C function: DONE, or FAILED + the kernel's status;
0 only when compiled code raised (numba then prints the exception and returns 0)."""


def advance_function(args, after):
    """A C-callable step of the compiled kernel: ``int64 f(void **arrays, double *scalars, double t1)``.

    ``args`` are the arguments of ``sample`` (kernel.sample) with ``args[0]`` the times
    asked for, shape (1,), and ``args[2]`` the states there, shape (1, n); ``after`` is
    ``[t, y, *rest]``. f sets ``args[0][0] = t1``, runs ``sample(*args)`` and, if it
    succeeds, sets ``t[0] = t1``, ``y`` = the state there and ``state_outputs(t1, y, *rest)``;
    it returns DONE, FAILED + sample's status (t and y then untouched), or 0 if compiled code
    raised.

    The wrapper is generated from the kinds of ``args`` (each array's number of dimensions,
    each scalar's type: shapes are passed at run time), so a change of sample's arguments
    passes through; it is compiled once per kind signature and cached like the kernel.
    Returns (cfunc, arrays, scalars): the pointers and the numbers for f's first two arguments.
    """
    import numpy as np

    k = kernel()
    arrays, scalars, unpack, call = [], [], [], []

    def array(a):
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous):
            raise TypeError(f"advance_function: expected C-contiguous float64 arrays, got {type(a).__name__}")
        j = len(arrays)
        arrays.append(a.ctypes.data)
        dims = []
        for n in a.shape:
            dims.append(f"int(s[{len(scalars)}])")
            scalars.append(float(n))
        unpack.append(f"    a{j} = carray(p[{j}], ({', '.join(dims)},), float64)")
        return f"a{j}"

    for a in args:
        if isinstance(a, np.ndarray):
            call.append(array(a))
        elif isinstance(a, (bool, np.bool_)):
            call.append(f"s[{len(scalars)}] != 0.0")
            scalars.append(float(a))
        elif isinstance(a, (int, np.integer)):
            call.append(f"int(s[{len(scalars)}])")
            scalars.append(float(a))
        elif isinstance(a, (float, np.floating)):
            call.append(f"s[{len(scalars)}]")
            scalars.append(float(a))
        else:
            raise TypeError(f"advance_function: cannot pass a {type(a).__name__} to C")
    t, y, *rest = (array(a) for a in after)
    t_eval, Y = call[0], call[2]
    body = "\n".join([
        "def advance(p, s, t1):",
        *unpack,
        f"    {t_eval}[0] = t1",
        f"    status = k.sample({', '.join(call)})[1]",
        "    if status != k.OK:",
        f"        return {FAILED} + status",
        f"    {t}[0] = t1",
        f"    for j in range({Y}.shape[1]):",
        f"        {y}[j] = {Y}[0, j]",
        f"    k.state_outputs(t1, {y}, {', '.join(rest)})",
        f"    return {DONE}",
    ])
    f = _advance_module(k.__name__, body).advance
    return f, np.array(arrays, dtype=np.uintp), np.array(scalars)


def _advance_module(kernel_name, body):
    """The generated wrapper as a module at a stable path beside the kernel's copy, so that
    numba's cache finds it again (a cfunc's cache, like a function's, is keyed by its file)."""
    import numba

    source = ("# generated by cablestation.compiled.advance_function: do not edit\n"
              f"import {kernel_name} as k\nfrom numba import carray, cfunc, float64, types\n\n"
              "SIGNATURE = types.int64(types.CPointer(types.voidptr), types.CPointer(types.float64), types.float64)\n\n"
              f"{body}\n\n\nadvance = cfunc(SIGNATURE, cache=True)(advance)\n")
    tag = hashlib.sha256(source.encode() + numba.__version__.encode()).hexdigest()[:16]
    name = f"cablestation_advance_{tag}"
    if name in sys.modules:
        return sys.modules[name]
    path = core_path()[0] / f"{name}.py"
    if not path.is_file() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod          # before it runs: numba's cache records the module by name
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise
    return mod
