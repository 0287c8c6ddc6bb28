"""Run a command as on a machine without Python: a private mount namespace (``unshare -m``) in
which every Python install of this machine is covered by an empty folder (or an empty file for
a lone libpython or interpreter), so that nothing the FMU might load is there."""

import glob
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path


def python_paths():
    """The folders and files that make up this machine's Pythons."""
    folders = {sys.prefix, sys.base_prefix, sys.exec_prefix, os.path.expanduser("~/.pyenv")}
    for pattern in ("/usr/lib/python3*", "/usr/local/lib/python3*", "/usr/lib64/python3*", "/opt/*python*"):
        folders.update(glob.glob(pattern))
    files = set()
    for pattern in ("/usr/lib/*/libpython3*", "/usr/lib/libpython3*", "/usr/local/lib/libpython3*",
                    "/usr/bin/python3*", "/usr/local/bin/python3*"):
        files.update(p for p in glob.glob(pattern) if os.path.isfile(p) and not os.path.islink(p))
    # a system Python's prefix (/usr, /usr/local) is everyone's: its Python parts are the globs
    # above, and covering the whole of it would hide the C library and the host itself
    shared = {"/", "/usr", "/usr/local"}
    folders = sorted(os.path.realpath(f) for f in folders if os.path.isdir(f) and os.path.realpath(f) not in shared)
    # a folder inside one already covered is hidden with it (and could not be bound over)
    top = [f for f in folders if not any(f != g and f.startswith(g + os.sep) for g in folders)]
    files = [f for f in sorted(files) if not any(os.path.realpath(f).startswith(g + os.sep) for g in top)]
    return sorted(set(top)), files


def why_not():
    """Why the namespace cannot be made here (None if it can)."""
    if not shutil.which("unshare"):
        return "no unshare command (util-linux)"
    probe = subprocess.run(["unshare", "-m", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        return f"unshare -m is not permitted here ({probe.stderr.strip()})"
    return None


def run(args, cwd=None, timeout=600, env=None):
    """Run ``args`` with every Python hidden; the command first proves it (``python3`` must not
    start) and exits 97 if it does."""
    folders, files = python_paths()
    empty_dir = Path(tempfile.mkdtemp(prefix="cs-nopython-"))
    empty_file = empty_dir.with_suffix(".empty")
    empty_file.write_bytes(b"")
    binds = [f"mount --bind {shlex.quote(str(empty_dir))} {shlex.quote(f)}" for f in folders]
    binds += [f"mount --bind {shlex.quote(str(empty_file))} {shlex.quote(f)}" for f in files]
    script = " && ".join([*binds, "if command -v python3 >/dev/null 2>&1 && python3 -c pass 2>/dev/null; "
                          "then echo 'a Python is still there' >&2; exit 97; fi",
                          "exec " + shlex.join(str(a) for a in args)])
    try:
        return subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, cwd=cwd,
                              timeout=timeout, env=env)
    finally:
        shutil.rmtree(empty_dir, ignore_errors=True)
        empty_file.unlink(missing_ok=True)
