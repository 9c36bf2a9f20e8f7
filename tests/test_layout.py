"""The package's shape: data flows fem → modal → render (drawing) → render.app, with no import
cycle, no upward import, no private name taken from another module, and small modules; all of
it imported as ``voxmodal.*``, never by the folders' bare names.

Module names here are the folders' (``fem.cache`` for ``voxmodal.fem.cache``)."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
PACKAGES = ("fem", "modal", "render")
NAMESPACE = "voxmodal."
#: layer of each package; a module may import only its own layer or lower ones
LAYERS = {"fem": 0, "modal": 1, "render": 2, "render.app": 3}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
            if ".venv" not in p.parts}


def imports(name: str, path: Path) -> list[tuple[str, list[str], int]]:
    """(imported module, names taken from it, line) for every import, lazy ones included."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module == "voxmodal":
            out += [(f"voxmodal.{a.name}", [], node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            out.append((base, [a.name for a in node.names], node.lineno))
    return [(base.removeprefix(NAMESPACE), names, line) for base, names, line in out]


def graph() -> dict[str, set[str]]:
    """Module → our modules it imports (``from pkg import submodule`` counts the submodule)."""
    mods = modules()
    edges = {}
    for name, path in mods.items():
        targets = set()
        for base, names, _ in imports(name, path):
            if base.split(".")[0] not in PACKAGES:
                continue
            subs = {f"{base}.{n}" for n in names if f"{base}.{n}" in mods}
            targets |= subs or {base}
        edges[name] = targets - {name}
    return edges


def layer(name: str) -> int:
    return LAYERS["render.app"] if name.startswith("render.app") else LAYERS[name.split(".")[0]]


def test_the_graph_sees_the_real_imports():
    edges = graph()
    assert "fem.cache" in edges["modal.eigen.modes"]          # from fem.cache import ...
    assert "modal.eigen.slepc" in edges["modal.eigen.solvers"]  # from . import slepc
    assert "render.app.stages" in edges["render.app.scene"]    # from .stages import Runner


def test_no_upward_import():
    bad = [f"{src} imports {dst}" for src, dsts in graph().items() for dst in dsts
           if layer(dst) > layer(src)]
    assert not bad, bad


def test_no_import_cycle():
    edges, state, cycles = graph(), {}, []

    def visit(node, stack):
        state[node] = "open"
        for nxt in sorted(edges.get(node, ())):
            # a package's __init__ importing its own submodules is how a package is built
            if nxt.startswith(node + "."):
                continue
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    assert not cycles, cycles


def test_no_private_name_from_another_module():
    bad = [f"{name}:{line} takes {n} from {base}" for name, path in modules().items()
           for base, names, line in imports(name, path)
           if base.split(".")[0] in PACKAGES for n in names
           if n.startswith("_") and not n.startswith("__")]
    assert not bad, bad


@pytest.mark.parametrize("limit_lines, limit_function", [(400, 60)])
def test_modules_and_functions_stay_small(limit_lines, limit_function):
    big_modules, big_functions = [], []
    for name, path in modules().items():
        text = path.read_text()
        if len(text.splitlines()) > limit_lines:
            big_modules.append(name)
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                body = node.body[1:] if ast.get_docstring(node) else node.body
                code = {n.lineno for stmt in body for n in ast.walk(stmt)
                        if hasattr(n, "lineno")}
                if len(code) > limit_function:
                    big_functions.append(f"{name}.{node.name}: {len(code)}")
    assert not big_modules and not big_functions, (big_modules, big_functions)


BARE = r"(?<![\w.])(fem|modal|render)(?![\w])"
BARE_IMPORT = re.compile(rf"^\s*(>>> |\.\.\. )?(import [\w., ]*{BARE}|from {BARE})|"
                         rf"__import__\([\"']{BARE}", re.M)


def test_nothing_imports_the_folders_bare_names():
    """``import fem`` works in a checkout (the folder is on the path) but not for a user:
    sources, docstrings, tests, benchmarks and docs all say ``voxmodal``."""
    texts = [p for p in ROOT.rglob("*.py") if not {".venv", "build"} & set(p.parts)]
    texts += [ROOT / "README.md", *(ROOT / "docs").rglob("*.md")]
    bad = [f"{p.relative_to(ROOT)}:{text[:m.start()].count(chr(10)) + 1}"
           for p in texts for text in [p.read_text()] for m in BARE_IMPORT.finditer(text)]
    assert not bad, bad
