"""The compiled path: :mod:`cablestation.kernel` compiled by numba (the ``fast`` extra).

numba caches compiled code keyed by the path of the source file. A copy of the core that an FMU
extracts into a fresh temporary folder on each run would compile again every time, so the kernel
source is copied to a stable path named by its hash, in the user's cache directory
(``$CABLESTATION_CACHE_DIR``, else ``$XDG_CACHE_HOME/cablestation``, else
``~/.cache/cablestation``), imported from there, and compiled at most once per machine and
kernel version, whichever copy of the package asks for it.
"""

import hashlib
import importlib.util
import os
import sys
from pathlib import Path

_KERNEL = None
TABLEAU = "dop853.json"          # the kernel's coefficients, read from beside its source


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
    """Where the kernel's source is copied: cache_dir()/kernel-<hash>/cablestation_kernel_<hash>.py."""
    import numba

    here = Path(__file__).resolve().parent
    source, tableau = (here / "kernel.py").read_bytes(), (here / TABLEAU).read_bytes()
    tag = hashlib.sha256(source + tableau + numba.__version__.encode()).hexdigest()[:16]
    return cache_dir() / f"kernel-{tag}" / f"cablestation_kernel_{tag}.py", source


def _load():
    import numba

    path, source = kernel_path()
    tableau = (Path(__file__).resolve().parent / TABLEAU).read_bytes()
    for target, data in ((path.with_name(TABLEAU), tableau), (path, source)):
        if not target.is_file() or target.read_bytes() != data:
            target.parent.mkdir(parents=True, exist_ok=True)
            tmp = target.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(data)
            os.replace(tmp, target)    # atomic: a concurrent process sees the old file or the new
    name = path.stem
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    jit = numba.njit(cache=True)
    mod.rhs, mod.gaps = jit(mod.rhs_numba), jit(mod.gaps_numba)
    mod.combo, mod.sumsq, mod.dense_fill = jit(mod.combo_loop), jit(mod.sumsq_loop), jit(mod.dense_fill_loop)
    for f in mod.ALGORITHM:
        setattr(mod, f, jit(getattr(mod, f)))
    sys.modules[name] = mod
    return mod
