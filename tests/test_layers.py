"""The package's layers as docs/architecture.md draws them: each module imports only modules of
its own layer or of the layers below, at its top or inside a function, and no modules import
each other in a circle."""

import ast
import re
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "cablestation"
ARCHITECTURE = PACKAGE.parent / "docs" / "architecture.md"

LAYERS = {           # lowest first; a module by its path below cablestation/ (a package stands for its modules)
    "ground": ["rotations", "case", "caseio", "cases", "checks", "defaults", "errors"],
    "physics": ["cables", "chains"],
    "kernel": ["core", "compiled"],
    "models": ["nonlinear", "equilibrium", "linear", "propagator", "coords"],
    "responses": ["responses"],
    "services": ["api", "studies", "plots", "report", "fmu", "sweep"],
    "faces": ["cli"],
}
ROOT = ""            # cablestation/__init__.py: its top imports only errors; the rest on first use


def rank(name):
    """The layer's number of a module (0 = ground); KeyError for a module in no layer."""
    for i, names in enumerate(LAYERS.values()):
        if name in names or name.split(".")[0] in names:
            return i
    raise KeyError(name)


def modules():
    """Every module of the package: dotted name below cablestation ("" for the package itself) -> path."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports(name, path):
    """(line, module imported, at the top?) for each import of the package's own modules."""
    tree = ast.parse(path.read_text())
    parts = name.split(".") if name else []
    package = parts if path.name == "__init__.py" else parts[:-1]
    top = {id(node) for node in tree.body}
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
            elif node.module and (node.module + ".").startswith("cablestation."):
                base = []
            else:
                continue
            module = node.module or ""
            if not node.level:
                module = module.split(".", 1)[1] if "." in module else ""
            mod = base + (module.split(".") if module else [])
            # "from .x import y": y may be a module (sweep.spec) or a name in x
            targets = [".".join(mod + [a.name]) for a in node.names] + [".".join(mod)]
        elif isinstance(node, ast.Import):
            targets = [a.name.split(".", 1)[1] for a in node.names if a.name.startswith("cablestation.")]
        else:
            continue
        found += [(node.lineno, t, id(node) in top) for t in targets]
    known = modules()
    return sorted({(line, t, at_top) for line, t, at_top in found if t in known})


def test_every_module_has_a_layer():
    missing = []
    for m in modules():
        try:
            m == ROOT or rank(m)
        except KeyError:
            missing.append(m)
    assert not missing, f"modules without a layer in LAYERS (and docs/architecture.md): {missing}"


def test_each_module_imports_only_its_layer_and_those_below():
    wrong = []
    for name, path in modules().items():
        for line, target, _ in imports(name, path):
            if name == ROOT or target == ROOT:
                continue
            if rank(target) > rank(name):
                wrong.append(f"{path.relative_to(PACKAGE.parent)}:{line} ({_layer(name)}) imports {target} "
                             f"({_layer(target)})")
    assert not wrong, "imports from a layer above:\n" + "\n".join(wrong)


def test_the_package_root_imports_only_the_ground_at_its_top():
    top = [t for _, t, at_top in imports(ROOT, PACKAGE / "__init__.py") if at_top]
    assert top and all(rank(t) == 0 for t in top), top


def test_no_import_circle():
    graph = {name: {t for _, t, _ in imports(name, path) if t != ROOT and t != name}
             for name, path in modules().items() if name != ROOT}
    for name in list(graph):          # a package's __init__ importing its own modules is no circle
        graph[name] -= {m for m in graph if m.startswith(name + ".")}
    state, stack = {}, []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == "open":
                pytest.fail("import circle: " + " -> ".join(stack[stack.index(n):] + [n]))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = "done"

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_the_kernel_imports_nothing_but_numpy_numba_and_the_standard_library():
    for path in (PACKAGE / "core").glob("*.py"):
        tree = ast.parse(path.read_text())
        names = {a.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
        names |= {node.module.split(".")[0] for node in ast.walk(tree)
                  if isinstance(node, ast.ImportFrom) and node.module and not node.level
                  and not (node.module + ".").startswith("cablestation.core.")}      # core's own modules
        beyond = names - set(sys.stdlib_module_names) - {"numpy", "numba"}
        assert not beyond, f"{path.name} imports {sorted(beyond)}"


def test_the_architecture_page_draws_these_layers():
    text = ARCHITECTURE.read_text()
    drawing = text[text.index("```"):text.index("```", text.index("```") + 3)]
    rows = [line.split()[0] for line in drawing.splitlines()[1:] if re.match(r"^ [a-z]", line)]
    assert rows == list(reversed(list(LAYERS))), rows
    for names in LAYERS.values():
        for m in names:
            shown = m + ("/" if (PACKAGE / m).is_dir() else ".py")
            assert shown in drawing, f"{shown} is not in docs/architecture.md's drawing"


def _layer(name):
    return list(LAYERS)[rank(name)]
