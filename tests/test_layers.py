"""The package's layers import downward only: data -> sim / accel -> envs -> agents -> training / evaluation / deploy
-> cli.

Every ``import`` in every module under mjfrontal/ counts, at the top of a file or inside a function (a function-level
import hides an import loop, it does not remove it), relative or absolute. A layer may import from its own layer and
from any below it; training, evaluation and deploy are one level (they may use each other), and so are sim and accel
(the optional C++ kernels: they need only data's cache folder, and agents' fast DQN uses them).
"""
from __future__ import annotations

import ast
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
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            if target == "mjfrontal":  # `from .. import envs`: the names are the modules
                for alias in node.names:
                    sub = f"mjfrontal.{alias.name}"
                    top = alias.name in RANK or alias.name in TOP_MODULES
                    yield node.lineno, sub if top else target
            else:
                yield node.lineno, target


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
