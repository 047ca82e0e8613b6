"""The house rules of the code, counted from its syntax tree: module and function sizes, no
import loop, and no module reaching into another's private names."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

from tests.conftest import REPO_ROOT

PACKAGE = "mjx_graspadmm"
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 60


def _sources() -> dict[str, Path]:
    """Dotted module name -> file, for the package and the bench scripts."""
    files = sorted((REPO_ROOT / PACKAGE).rglob("*.py")) + sorted((REPO_ROOT / "bench").glob("*.py"))
    out = {}
    for p in files:
        parts = list(p.relative_to(REPO_ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


SOURCES = _sources()
TREES = {name: ast.parse(p.read_text(), str(p)) for name, p in SOURCES.items()}


def _runtime_imports(name: str, tree: ast.Module):
    """(node, absolute target module, imported names) of every import outside
    ``if TYPE_CHECKING:`` blocks (annotations only, never executed)."""
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    is_pkg = SOURCES[name].name == "__init__.py"
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                here = name.split(".") if is_pkg else name.split(".")[:-1]
                here = here[:len(here) - node.level + 1]
                base = ".".join(here + ([base] if base else []))
            yield node, base, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield node, a.name, []


def test_modules_and_functions_are_short():
    long_modules = {n: len(p.read_text().splitlines()) for n, p in SOURCES.items()
                    if len(p.read_text().splitlines()) > MAX_MODULE_LINES}
    long_functions = {f"{n}.{f.name}": f.end_lineno - f.lineno + 1
                      for n, t in TREES.items() for f in ast.walk(t)
                      if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                      and f.end_lineno - f.lineno + 1 > MAX_FUNCTION_LINES}
    assert not long_modules, long_modules
    assert not long_functions, long_functions


def test_no_import_loop():
    """Depth-first search of the package's runtime import graph: 0 cycles."""
    graph = defaultdict(set)
    for name, tree in TREES.items():
        for _, target, names in _runtime_imports(name, tree):
            for t in [target] + [f"{target}.{n}" for n in names]:
                # ``from mjx_graspadmm import x`` depends on the submodule, not the package
                if t in SOURCES and t != name and not (t == PACKAGE and names):
                    graph[name].add(t)
    cycles, state = [], {}

    def visit(n, path):
        state[n] = "open"
        for m in sorted(graph[n]):
            if state.get(m) == "open":
                cycles.append(path[path.index(m):] + [m])
            elif m not in state:
                visit(m, path + [m])
        state[n] = "done"

    for n in sorted(SOURCES):
        if n not in state:
            visit(n, [n])
    assert not cycles, cycles


def test_no_private_name_crosses_a_module():
    """0 imports of a ``_name`` from another of our modules, 0 ``module._name`` accesses on
    one of them (MJX's own ``_impl`` fields are MJX's API for its data, not ours)."""
    ours = {n.rsplit(".", 1)[-1] for n in SOURCES} | {"bench"}
    bad = []
    for name, tree in TREES.items():
        aliases = set()
        for node, target, names in _runtime_imports(name, tree):
            if not (target == PACKAGE or target.startswith((PACKAGE + ".", "bench"))):
                continue
            bad += [f"{name}: from {target} import {n}" for n in names
                    if n.startswith("_") and not n.startswith("__")]
            if target.rsplit(".", 1)[-1].startswith("_") and target != name:
                bad.append(f"{name}: import {target}")
            for a in node.names:
                aliases.add((a.asname or a.name).split(".")[-1])
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases & ours and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                bad.append(f"{name}:{node.lineno}: {node.value.id}.{node.attr}")
    assert not bad, bad


# The package's layers, top first (README's Layout): a module imports from its own layer or
# those above it, so data flows one way.
LAYERS = (("config", "config_rules", "fileio", "program_cache"),
          ("geometry", "rotations", "quality"),
          ("assets",),
          ("scene",),
          ("init",),
          ("mjx_pieces", "mjx_collision", "hand_model", "gpu_filter", "admm", "methods"),
          ("validate_qp",),
          ("validate", "disturbance", "validate_pool", "settle"),
          ("dataset", "schema", "metrics", "distributed", "template_library"),
          ("run_config", "stages", "run_state", "report", "pipeline"),
          ("peer_frames",),
          ("merge", "export", "grasp_io", "render", "run", "hand"))


def test_imports_flow_down_the_layers():
    rank = {m: i for i, layer in enumerate(LAYERS) for m in layer}
    top = lambda dotted: dotted.split(".")[1] if dotted.count(".") else None  # noqa: E731
    unplaced = {top(n) for n in SOURCES if n.startswith(PACKAGE + ".")} - set(rank)
    assert not unplaced, f"modules missing from LAYERS: {unplaced}"
    upward = []
    for name, tree in TREES.items():
        if not name.startswith(PACKAGE + "."):
            continue
        for node, target, names in _runtime_imports(name, tree):
            for t in [target] + [f"{target}.{n}" for n in names]:
                if t.startswith(PACKAGE + ".") and rank.get(top(t), -1) > rank[top(name)]:
                    upward.append(f"{name}:{node.lineno} imports {t}")
    assert not upward, upward
