"""The cases shipped with the package, one TOML file each (read them with :func:`cablestation.caseio.load_case`)."""

from importlib import resources


def bundled_cases() -> list[str]:
    """Names of the cases shipped with the package.

    Returns
    -------
    list of str
        Sorted names, each loadable with :func:`cablestation.caseio.load_case`.
    """
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir() if p.name.endswith(".toml"))
