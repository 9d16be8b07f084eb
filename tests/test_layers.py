"""The layers are the folders: each subpackage of ``gait_trainer`` depends only downward, the core
packages import nothing from the layers above them, and no module imports itself in a cycle.

Read from the code's own imports (every ``import`` and ``from`` statement, those inside functions
too), so a new import that breaks a rule fails here.
"""
import ast
import functools
from pathlib import Path

import pytest

from helpers import ROOT

SRC = ROOT / "src"
#: each layer may import from itself and the layers before it, never after
LAYERS = [
    ["climber_msgs_py"],
    ["climber_sim"],
    ["leg_agent"],
    ["climber_sim.envs"],        # the PettingZoo / Gymnasium wrappers: the model and the legs
    ["gait_trainer"],            # the core: runs, GA, checkpoints, criteria, summaries, plots
    ["gait_trainer.bags"],
    ["gait_trainer.graph", "gait_trainer.studies"],
    ["gait_trainer.bench"],
    ["gait_trainer.cli"],        # the entry-point modules named in ENTRY_POINTS
]
#: the thin verbs ``python -m gait_trainer.X`` runs: the top of the stack
ENTRY_POINTS = {"gait_trainer.experiment", "gait_trainer.launch", "gait_trainer.replay",
                "gait_trainer.bag", "gait_trainer.study", "gait_trainer.q_study"}
#: optional heavy dependencies, imported inside functions where used (never at module level in
#: the pure core)
HEAVY = ("rclpy", "matplotlib")
PURE = ("climber_sim", "leg_agent", "gait_trainer")
ROS_MODULES = {"climber_sim.sim_node", "climber_sim.viz", "leg_agent.leg_node"}


def modules() -> dict[str, Path]:
    out = {}
    for path in SRC.glob("*/*/**/*.py"):
        rel = path.relative_to(SRC).parts[1:]
        if rel[0] != path.relative_to(SRC).parts[0]:  # not the package (a launch file, ...)
            continue
        name = ".".join(rel)[:-3]
        out[name.removesuffix(".__init__")] = path
    return out


def imports(name: str, path: Path) -> list[tuple[str, bool]]:
    """(imported module, at module level?) for every import in a module."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    top = {id(n) for n in tree.body}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[:len(parts) - node.level + 1]
                base = ".".join(parts + ([node.module] if node.module else []))
            out.append((base, id(node) in top))
            out += [(f"{base}.{a.name}", id(node) in top) for a in node.names]
    return out


def layer(name: str) -> int:
    if name in ENTRY_POINTS:
        return len(LAYERS) - 1
    best = None
    for i, group in enumerate(LAYERS):
        for prefix in group:
            if name == prefix or name.startswith(prefix + "."):
                if best is None or len(prefix) > len(best[1]):
                    best = (i, prefix)
    assert best is not None, name
    return best[0]


MODULES = modules()


@functools.lru_cache(maxsize=1)
def edges() -> dict[str, set[str]]:
    out = {}
    for name, path in MODULES.items():
        out[name] = {m for m, _ in imports(name, path) if m in MODULES and m != name}
    return out


def test_every_module_is_in_a_layer():
    assert len(MODULES) > 60
    for name in MODULES:
        layer(name)


@pytest.mark.parametrize("name", sorted(MODULES))
def test_imports_go_only_downward(name):
    mine = layer(name)
    up = [m for m in edges()[name] if layer(m) > mine]
    assert not up, f"{name} (layer {mine}) imports from a higher layer: {up}"


def test_the_core_imports_no_heavy_dependency_at_module_level():
    for name, path in MODULES.items():
        if name.split(".")[0] not in PURE or layer(name) > 3 or name in ROS_MODULES:
            continue
        top = [m for m, at_top in imports(name, path) if at_top and m.split(".")[0] in HEAVY]
        assert not top, f"{name} imports {top} at module level"


def test_no_import_cycles():
    graph = dict(edges())
    # a package's __init__ re-exporting its own modules is not a cycle of logic
    graph = {n: {m for m in deps if not n.startswith(m + ".")} for n, deps in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycle = stack[stack.index(m):] + [m]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
