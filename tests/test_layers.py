"""The package's layers import downward only: data -> sim / accel -> envs -> agents -> training / evaluation / deploy
-> cli (the rule as written for contributors: docs/layout.md). And no module imports itself round a circle, inside a
layer or across: a circle's first import runs a module half made.

Every ``import`` in every module under mjfrontal/ counts, at the top of a file or inside a function (a function-level
import hides an import loop, it does not remove it), relative or absolute. A layer may import from its own layer and
from any below it; training, evaluation and deploy are one level (they may use each other), and so are sim and accel
(the optional C++ kernels: they need only data's cache folder, and agents' fast DQN uses them).
"""
from __future__ import annotations

import ast
from itertools import pairwise
from pathlib import Path

import mjfrontal

PACKAGE = Path(mjfrontal.__file__).parent
RANK = {"base": 0, "data": 1, "sim": 2, "accel": 2, "envs": 3, "agents": 4, "training": 5, "evaluation": 5, "deploy": 5,
        "cli": 6}
TOP_MODULES = {"extras": "base", "fields": "base", "files": "base",  # small helpers every layer may use
               "arguments": "data",  # argparse types of the command lines: TargetAction checks with data.grid
               "cli": "cli", "__init__": "cli"}  # the package root imports the envs (it registers their ids)

# Upward imports still there, each with its reason. Only ever shrink this: any other upward import fails.
# (file relative to mjfrontal/, the imported module)
ALLOWED: set[tuple[str, str]] = set()


def layer_of(module: str) -> str:
    """'mjfrontal.accel.kernels.build' -> 'accel'; top-level modules by TOP_MODULES."""
    parts = module.split(".")
    assert parts[0] == "mjfrontal", module
    if len(parts) == 1:
        return TOP_MODULES["__init__"]
    if parts[1] in RANK:
        return parts[1]
    assert parts[1] in TOP_MODULES, f"{module}: a new top-level module: give it a layer in TOP_MODULES"
    return TOP_MODULES[parts[1]]


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path):
    """(line, absolute module name) of every import in ``path``, top-level and nested."""
    name = module_name(path)
    yield from imports_in(path.read_text(), name if path.name == "__init__.py" else name.rpartition(".")[0], path)


def imports_in(source: str, package: str, filename="<source>"):
    """(line, absolute module name) of every import in ``source``, a module of ``package``."""
    for node in ast.walk(ast.parse(source, str(filename))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            target = _from_target(node, package)
            if target == "mjfrontal":  # `from .. import envs`: the names are the modules
                for alias in node.names:
                    sub = f"mjfrontal.{alias.name}"
                    top = alias.name in RANK or alias.name in TOP_MODULES
                    yield node.lineno, sub if top else target
            else:
                yield node.lineno, target


def _from_target(node: ast.ImportFrom, package: str) -> str:
    """The absolute module of ``from X import ...`` in a module of ``package``."""
    if not node.level:
        return node.module
    base = package.split(".")
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def module_edges(source: str, package: str, modules: set[str], filename="<source>"):
    """(line, module) of every module of ``modules`` that ``source`` imports, at the top or inside a function:
    ``from . import native`` is the module ``native``, ``from .orbit import TILTS`` the module ``orbit``, and a
    package's name its ``__init__``."""
    def module_of(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    for node in ast.walk(ast.parse(source, str(filename))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            target = _from_target(node, package)
            names = [f"{target}.{alias.name}" if f"{target}.{alias.name}" in modules else target
                     for alias in node.names]
        else:
            continue
        for name in names:
            if (found := module_of(name)) is not None:
                yield node.lineno, found


def import_graph() -> dict[str, dict[str, int]]:
    """module -> {module it imports: the line of the first such import}, over the whole package."""
    paths = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}
    graph = {}
    for name, path in paths.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        graph[name] = {}
        for line, target in module_edges(path.read_text(), package, set(paths), path):
            if target != name:
                graph[name].setdefault(target, line)
    return graph


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One circle (a list of modules, the first repeated at the end) through each strongly connected group of
    ``graph`` (Tarjan's algorithm, iterative), in a stable order."""
    index, low, on_stack, stack, groups = {}, {}, set(), [], []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root), on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child), on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                group = set()
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    group.add(member)
                    if member == node:
                        break
                if len(group) > 1:
                    groups.append(group)
    return [_circle(graph, group) for group in sorted(groups, key=min)]


def _circle(graph, group: set[str]) -> list[str]:
    """A shortest circle from the group's first module back to it, inside the group (breadth first)."""
    start = min(group)
    came_from = {start: None}
    queue = [start]
    for node in queue:
        for child in sorted(graph[node]):
            if child == start:
                path = [node]
                while came_from[path[-1]] is not None:
                    path.append(came_from[path[-1]])
                return [start, *reversed(path[:-1]), start] if len(path) > 1 else [start, node, start]
            if child in group and child not in came_from:
                came_from[child] = node
                queue.append(child)
    raise AssertionError(f"no circle in {sorted(group)}")


def upward(mine: str, imports) -> list[tuple[int, str, str]]:
    """(line, module, its layer) of the imports from a layer above ``mine``."""
    return [(line, target, layer_of(target)) for line, target in imports
            if target.split(".")[0] == "mjfrontal" and RANK[layer_of(target)] > RANK[mine]]


def upward_imports():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        mine = layer_of(module_name(path))
        found += [(str(path.relative_to(PACKAGE)), line, mine, target, theirs)
                  for line, target, theirs in upward(mine, imported_modules(path))]
    return found


def test_resolves_relative_imports():
    path = PACKAGE / "agents" / "policies.py"
    targets = {t for _, t in imported_modules(path)}
    assert "mjfrontal.envs.frontal_shot" in targets and "mjfrontal.agents.network" in targets
    assert layer_of("mjfrontal.accel.kernels.build") == "accel" and layer_of("mjfrontal") == "cli"


def test_finds_an_upward_import_hidden_in_a_function():
    # the loop this test was written against: agents/policies.py loading the Q-network from training/weights
    source = ("from .network import TableINet\n"
              "def make_agent(spec):\n"
              "    from ..training.weights import load_qnet\n"
              "    import mjfrontal.deploy.onnx\n"
              "    from .. import evaluation, extras\n")
    found = upward("agents", imports_in(source, "mjfrontal.agents"))
    assert found == [(3, "mjfrontal.training.weights", "training"), (4, "mjfrontal.deploy.onnx", "deploy"),
                     (5, "mjfrontal.evaluation", "evaluation")]


def test_layers_import_downward_only():
    bad = [f"mjfrontal/{file}:{line}: {mine} imports {target} ({theirs}, a layer above)"
           for file, line, mine, target, theirs in upward_imports() if (file, target) not in ALLOWED]
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_allow_list_has_no_stale_entries():
    present = {(file, target) for file, _, _, target, _ in upward_imports()}
    assert ALLOWED <= present, f"fixed, remove from ALLOWED: {sorted(ALLOWED - present)}"


def test_finds_an_import_circle_hidden_in_a_function():
    # the circle this test was written against, inside data/: hpid -> detected -> synthetic.dataset -> hpid
    sources = {"mjfrontal.data.hpid": "def load_hpid():\n    from .detected import detect_hpid\n",
               "mjfrontal.data.detected": "from .cache import cache_root\n"
                                          "def layout_folder():\n    from .synthetic.dataset import PERSONS\n",
               "mjfrontal.data.synthetic.dataset": "from ..hpid import load_hpid\n",
               "mjfrontal.data.cache": "import os\n",
               "mjfrontal.sim.flight": "from . import native\n", "mjfrontal.sim.native": "import ctypes\n",
               "mjfrontal.sim": "from .flight import Flight\n"}
    packages = {"mjfrontal.sim"}  # an __init__: its own package

    def package(name):
        return name if name in packages else name.rpartition(".")[0]

    graph = {name: {target: line for line, target in module_edges(text, package(name), set(sources))}
             for name, text in sources.items()}
    assert graph["mjfrontal.sim.flight"] == {"mjfrontal.sim.native": 1}  # the submodule, not the package
    assert cycles(graph) == [["mjfrontal.data.detected", "mjfrontal.data.synthetic.dataset", "mjfrontal.data.hpid",
                              "mjfrontal.data.detected"]]


def test_no_import_circles():
    graph = import_graph()
    found = [" -> ".join(f"{a} (line {graph[a][b]})" for a, b in pairwise(circle)) + f" -> {circle[-1]}"
             for circle in cycles(graph)]
    assert not found, "import circles (each import at its line, top-level or in a function):\n" + "\n".join(found)
