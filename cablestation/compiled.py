"""The compiled path: :mod:`cablestation.core.kernel` compiled by numba (the ``fast`` extra).

numba caches compiled code keyed by the path of the source file. A copy of the core that an FMU
extracts into a fresh temporary folder on each run would compile again every time, so the kernel
source (with its tableau and its sibling orbit.py) is copied to a stable path named by its hash,
in the user's cache directory (``$CABLESTATION_CACHE_DIR``, else ``$XDG_CACHE_HOME/cablestation``,
else ``~/.cache/cablestation``), imported from there, and compiled at most once per machine and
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

_KERNEL = None
TABLEAU = "dop853.json"          # the kernel's coefficients, read from beside its source
_HERE = Path(__file__).resolve().parent
# Read when this module is imported (the propagator imports it): a copy of the core in an FMU
# extraction that the host deletes after a run stays in sys.modules, and a later instance in
# the same process compiles from these bytes instead of missing files (the numpy path, silently).
KERNEL_SOURCE, TABLEAU_SOURCE = (_HERE / "core" / "kernel.py").read_bytes(), (_HERE / "core" / TABLEAU).read_bytes()
ORBIT = "orbit.py"               # the kernel's sibling module (core/orbit.py), copied beside it
ORBIT_SOURCE = (_HERE / "core" / ORBIT).read_bytes()
_SAMPLER = None
SAMPLE_SIGNATURE = ("UniTuple(i8, 2)(f8[::1], i8, f8[:, ::1], f8[::1], f8[::1], f8[::1], f8[:, ::1], f8[:, ::1], "
                    "f8[:, ::1], f8[:, ::1], f8[::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8[::1], f8, f8[::1], "
                    "f8[::1], b1)")
"""numba's type of kernel.sample as the propagator calls it (C-contiguous arrays)."""


def cache_dir():
    """The folder holding the kernel copies and numba's cache."""
    if os.environ.get("CABLESTATION_CACHE_DIR"):
        return Path(os.environ["CABLESTATION_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cablestation"


def kernel():
    """The kernel module with its primitives bound to the compiled RHS; raises ImportError
    without numba."""
    global _KERNEL
    if _KERNEL is None:
        _KERNEL = _load()
    return _KERNEL


def kernel_path():
    """Where the kernel's source is copied: cache_dir()/kernel-<hash>/cablestation_kernel_<hash>.py
    (its tableau and orbit.py beside it)."""
    import numba

    source, tableau = KERNEL_SOURCE, TABLEAU_SOURCE
    tag = hashlib.sha256(source + tableau + ORBIT_SOURCE + numba.__version__.encode()).hexdigest()[:16]
    return cache_dir() / f"kernel-{tag}" / f"cablestation_kernel_{tag}.py", source


def _load():
    import numba

    path, source = kernel_path()
    for target, data in ((path.with_name(TABLEAU), TABLEAU_SOURCE), (path.with_name(ORBIT), ORBIT_SOURCE),
                         (path, source)):
        if not target.is_file() or target.read_bytes() != data:
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(data)
            os.replace(tmp, target)    # atomic: a concurrent process sees the old file or the new
    name = path.stem
    if name in sys.modules:
        return sys.modules[name]
    # a package of its folder, so that the kernel's relative import finds the orbit.py beside it
    spec = importlib.util.spec_from_file_location(name, path, submodule_search_locations=[str(path.parent)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod          # before it runs: its import of .orbit looks the package up
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        del sys.modules[name]
        raise
    jit = numba.njit(cache=True)
    orbit = sys.modules[f"{name}.orbit"]
    for f in orbit.FUNCTIONS:               # compiled copies, where orbit.py and the kernel call them
        setattr(orbit, f, jit(getattr(orbit, f)))
    for f in mod.ORBIT:
        setattr(mod, f, getattr(orbit, f))
    mod.rhs, mod.gaps = jit(mod.rhs_numba), jit(mod.gaps_numba)
    mod.combo, mod.sumsq, mod.dense_fill = jit(mod.combo_loop), jit(mod.sumsq_loop), jit(mod.dense_fill_loop)
    inline = numba.njit(cache=True, inline="always")     # small helpers: no call (and no array passing) per use
    for f in mod.ALGORITHM:
        setattr(mod, f, (inline if f in mod.INLINE else jit)(getattr(mod, f)))
    return mod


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
    """cache_dir()/aot-<tag>/cablestation_aot_<tag><extension suffix>, the tag hashing the kernel's
    source, tableau and orbit.py (compiled in as constants), numba's version file (read, not imported:
    finding the module must not import numba) and Python's version; raises ImportError without
    numba."""
    spec = importlib.util.find_spec("numba")
    if spec is None or not spec.origin:
        raise ImportError("numba is not installed")
    version = (Path(spec.origin).parent / "_version.py").read_bytes()
    sources = KERNEL_SOURCE + TABLEAU_SOURCE + ORBIT_SOURCE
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
    path = kernel_path()[0].parent / f"{name}.py"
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
