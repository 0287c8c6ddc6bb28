"""The Python an FMU's native layer loads: ``python python_info.py`` prints it as JSON.

Run at build time by ``cablestation.fmu`` (written to the FMU as resources/python.json) and,
when the environment variable CABLESTATION_PYTHON names a python, by the FMU's native layer
at load time. Standard library only: it runs in any Python.
"""

import json
import os
import site
import sys
import sysconfig


def libpython():
    """Path of this interpreter's shared libpython, or "" if it has none."""
    var = sysconfig.get_config_var
    names = [n for n in (var("INSTSONAME"), var("LDLIBRARY")) if n and ".so" in n]
    dirs = [d for d in (var("LIBDIR"), var("LIBPL"), os.path.join(sys.base_prefix, "lib")) if d]
    if var("MULTIARCH") and var("LIBDIR"):
        dirs.insert(1, os.path.join(var("LIBDIR"), var("MULTIARCH")))
    for d in dirs:
        for n in names:
            path = os.path.join(d, n)
            if os.path.isfile(path):
                return os.path.realpath(path)
    return ""


def info():
    """What the native layer needs (executable, libpython) and what explains it."""
    return {"executable": sys.executable, "libpython": libpython(),
            "version": f"{sys.version_info[0]}.{sys.version_info[1]}", "prefix": sys.prefix,
            "exec_prefix": sys.exec_prefix, "base_prefix": sys.base_prefix,
            "site_packages": site.getsitepackages()}


if __name__ == "__main__":
    print(json.dumps(info(), ensure_ascii=False, indent=1))
