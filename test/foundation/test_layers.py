"""The package's layers, checked on its source (AST: nothing is imported, the check takes ~0.2 s).

A *unit* is a top-level subpackage or module of ``kinova_safe_compliance``. Each unit sits in one
layer and imports only units of its own layer or below::

    layer       units                                                  ROS imports
    0 base      errors, resources, contract, contract_doc, rejections  none
    1 wire      wire: CDR bytes <-> arrays, JointState/Wrench checks   none
    2 cores     description, dynamics, sim, rdt, estimation, control,  none
                stamp_pairing; the pipelines (estimation/pipeline.py,
                control/pipeline.py) on top of their core's modules
    3 replay    bags: reads bags, replays the pipelines offline;       none
                engine: the lockstep graph's cores in one process
    4 adapters  nodes, tools, experiments, bench                       nodes/, tools/, ROS_MODULES

That is wire -> cores -> pipelines -> nodes / tools / experiments (the design's §9).

Rules (each a test below):

1. ROS (rclpy, rosidl*, and the message packages in ``ROS``) is imported only in ``nodes/``,
   ``tools/`` and the modules of ``ROS_MODULES``: ``experiments/live_parameters.py`` is a ROS
   client that sets parameters on a running graph (every other experiment module runs its graph
   as processes, through ``tools.bringup``, and imports no ROS). An entry that no longer imports
   ROS fails too, so the list stays minimal.
2. A unit imports no unit of a higher layer: the pure cores (and wire, bags) never import an
   adapter; a core module other than a pipeline (and the package's ``__init__``, which
   re-exports it) imports no pipeline.
3. No import cycle between units. ``KNOWN_CYCLE_EDGES`` lists the imports that close today's
   cycles among the adapters, each with the module that makes it: they are to be removed (then
   the entry must go: a listed edge that no longer exists fails).
4. The bag tools (``bags/``, ``tools/bag_record.py``, ``tools/bag_replay.py``) import no node code.
5. Every unit is in the table: a new top-level module must be given a layer here.

Imports inside functions count; imports by name at run time (``importlib``) do not.
"""

from __future__ import annotations

import ast
import collections
from pathlib import Path

import pytest

import kinova_safe_compliance

PACKAGE = Path(kinova_safe_compliance.__file__).parent

LAYERS = {
    "base": ("errors", "resources", "contract", "contract_doc", "rejections", "ros_domain", "timing_modes"),
    "wire": ("wire",),
    "cores": ("description", "dynamics", "sim", "rdt", "estimation", "control", "stamp_pairing"),
    "replay": ("bags", "engine"),
    "adapters": ("nodes", "tools", "experiments", "bench"),
}
ROS = ("rclpy", "rosidl", "sensor_msgs", "geometry_msgs", "std_msgs", "std_srvs", "diagnostic_msgs",
       "rcl_interfaces", "rosgraph_msgs", "builtin_interfaces")
ROS_UNITS = ("nodes", "tools")
ROS_MODULES = ("experiments/live_parameters.py",)
NO_NODES = ("bags/", "tools/bag_record.py", "tools/bag_replay.py")
KNOWN_CYCLE_EDGES: dict = {}


def _is_ros(module: str) -> bool:
    top = module.split(".")[0]
    return top in ROS or top.startswith("rosidl")


def _imports(path: Path, root: Path) -> list[tuple[str, int]]:
    """(absolute module name, line) of every import in ``path``, relative ones resolved."""
    package = [root.name, *path.relative_to(root).with_suffix("").parts]
    if path.name != "__init__.py":
        package = package[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            found.append((module, node.lineno))
            if len(module.split(".")) <= 2:  # `from pkg import unit`, `from pkg.unit import sub`
                found += [(f"{module}.{alias.name}", node.lineno) for alias in node.names]
    return found


def _unit(rel: Path) -> str:
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def check_layers(root: Path, layers=LAYERS, known_cycle_edges=KNOWN_CYCLE_EDGES) -> dict[str, list[str]]:
    """Every break of the rules of this module's docstring in the package at ``root``, by rule."""
    rank = {unit: i for i, units in enumerate(layers.values()) for unit in units}
    problems = collections.defaultdict(list)
    edges: dict[tuple[str, str], str] = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        name, unit = rel.as_posix(), _unit(rel)
        if len(rel.parts) == 1 and rel.name in ("__init__.py", "__main__.py"):
            continue  # the package itself is no unit
        if unit not in rank:
            problems["unlisted"].append(f"{name}: unit {unit!r} is in no layer")
            continue
        reported = set()
        for module, line in _imports(path, root):
            where = f"{name}:{line} imports {module}"
            if _is_ros(module) and unit not in ROS_UNITS and name not in ROS_MODULES:
                problems["ros"].append(where)
            parts = module.split(".")
            if parts[0] != root.name or len(parts) < 2 or (line, module) in reported:
                continue
            reported.add((line, module))
            other = parts[1]
            if other == unit:
                if (unit in layers["cores"] and parts[2:3] == ["pipeline"]
                        and rel.name not in ("pipeline.py", "__init__.py")):  # __init__ re-exports it
                    problems["layer"].append(f"{where}: a core module imports its pipeline")
                continue
            if other not in rank or (line, other) in reported:
                continue
            reported.add((line, other))
            edges.setdefault((unit, other), where)
            if rank[other] > rank[unit]:
                problems["layer"].append(f"{where}: {unit} ({_layer(layers, unit)}) is below "
                                         f"{other} ({_layer(layers, other)})")
            if other == "nodes" and name.startswith(NO_NODES):
                problems["bag_tools"].append(f"{where}: the bag tools use no node code")
    for module in ROS_MODULES:
        path = root / module
        if path.exists() and not any(_is_ros(m) for m, _ in _imports(path, root)):
            problems["ros"].append(f"{module} is in ROS_MODULES but imports no ROS: remove it from the list")
    for edge in known_cycle_edges:
        if edge not in edges:
            problems["cycle"].append(f"known cycle edge {edge[0]} -> {edge[1]} is gone: remove it from the list")
    graph = collections.defaultdict(set)
    for a, b in edges:
        if (a, b) not in known_cycle_edges:
            graph[a].add(b)
    for cycle in _cycles(graph):
        chain = [edges[(a, b)] for a, b in zip(cycle, cycle[1:] + cycle[:1])]
        problems["cycle"].append(" -> ".join(cycle + cycle[:1]) + ": " + "; ".join(chain))
    return dict(problems)


def _layer(layers, unit: str) -> str:
    return next(name for name, units in layers.items() if unit in units)


def _cycles(graph) -> list[list[str]]:
    """One cycle through each strongly connected component of more than one unit (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(_cycle_in(graph, set(component)))

    for v in sorted(list(graph)):
        if v not in index:
            visit(v)
    return found


def _cycle_in(graph, component: set) -> list[str]:
    """A shortest cycle through the component's first unit, by breadth-first search."""
    start = min(component)
    paths = collections.deque([[start]])
    while paths:
        path = paths.popleft()
        for w in sorted(graph[path[-1]] & component):
            if w == start:
                return path
            if w not in path:
                paths.append(path + [w])
    return sorted(component)


# --- the package as it is ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def problems():
    return check_layers(PACKAGE)


def test_ros_is_imported_only_by_nodes_tools_and_the_listed_modules(problems):
    assert problems.get("ros", []) == []


def test_no_unit_imports_a_higher_layer(problems):
    assert problems.get("layer", []) == []


def test_no_import_cycle_between_units(problems):
    assert problems.get("cycle", []) == []


def test_the_bag_tools_import_no_node_code(problems):
    assert problems.get("bag_tools", []) == []


def test_every_unit_has_a_layer(problems):
    assert problems.get("unlisted", []) == []


# --- the check itself: a fake package with one break of each rule --------------------------------

def _write(root: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return root


def _fake(tmp_path: Path, extra: dict[str, str]) -> Path:
    pkg = tmp_path / "kinova_safe_compliance"
    good = {
        "__init__.py": "",
        "errors.py": "",
        "wire/__init__.py": "from kinova_safe_compliance.errors import KinovaSafeComplianceError\n",
        "estimation/__init__.py": "",
        "estimation/residual.py": "import numpy as np\nfrom kinova_safe_compliance.wire import x\n",
        "estimation/pipeline.py": "from kinova_safe_compliance.estimation.residual import r\n",
        "bags/__init__.py": "from kinova_safe_compliance.estimation.pipeline import P\n",
        "nodes/__init__.py": "import rclpy\nfrom sensor_msgs.msg import JointState\n",
        "tools/__init__.py": "",
        "tools/bag_replay.py": "from rclpy.qos import QoSProfile\nfrom kinova_safe_compliance.bags import read\n",
        "experiments/__init__.py": "",
        "experiments/live_parameters.py": "def f():\n    import rclpy\n",
        "ros_domain.py": "",
        "timing_modes.py": "",
        "experiments/processes.py": "from kinova_safe_compliance.ros_domain import domain_in_use\n",
        "bench/__init__.py": "",
        "bench/replay.py": "from kinova_safe_compliance.timing_modes import mode_overrides\n",
        "tools/bench.py": "from kinova_safe_compliance import bench, experiments\n",
    }
    return _write(pkg, {**good, **extra})


def test_a_sound_fake_package_passes(tmp_path):
    assert check_layers(_fake(tmp_path, {})) == {}


@pytest.mark.parametrize("rule, files, says", [
    ("ros", {"control/__init__.py": "from rclpy.node import Node\n"}, "control/__init__.py:1 imports rclpy.node"),
    ("ros", {"wire/cdr.py": "def f():\n    from builtin_interfaces.msg import Time\n"},
     "wire/cdr.py:2 imports builtin_interfaces.msg"),
    ("ros", {"bags/io.py": "import rosidl_runtime_py\n"}, "bags/io.py:1 imports rosidl_runtime_py"),
    ("ros", {"experiments/table1.py": "import rclpy\n"}, "experiments/table1.py:1 imports rclpy"),
    ("ros", {"experiments/live_parameters.py": "x = 1\n"}, "live_parameters.py is in ROS_MODULES but imports no ROS"),
    ("layer", {"wire/cdr.py": "from kinova_safe_compliance.nodes.common import qos_for\n"},
     "wire/cdr.py:1 imports kinova_safe_compliance.nodes.common: wire (wire) is below nodes (adapters)"),
    ("layer", {"control/qp.py": "from ..experiments import report\n"},
     "control/qp.py:1 imports kinova_safe_compliance.experiments: control (cores) is below experiments"),
    ("layer", {"estimation/fusion.py": "from kinova_safe_compliance.estimation.pipeline import P\n"},
     "a core module imports its pipeline"),
    ("layer", {"wire/joint_state.py": "from kinova_safe_compliance.description import JOINT_NAMES\n"},
     "wire (wire) is below description (cores)"),
    ("cycle", {"sim/__init__.py": "from kinova_safe_compliance.estimation import residual\n",
               "estimation/residual.py": "from kinova_safe_compliance import sim\n"},
     "estimation -> sim -> estimation"),
    ("cycle", {"nodes/x.py": "from kinova_safe_compliance.tools import bringup\n",
               "tools/bringup.py": "import kinova_safe_compliance.nodes.x\n"}, "nodes -> tools -> nodes"),
    ("bag_tools", {"tools/bag_replay.py": "from kinova_safe_compliance.nodes.common import qos_for\n"},
     "tools/bag_replay.py:1 imports kinova_safe_compliance.nodes.common: the bag tools use no node code"),
    ("unlisted", {"helpers.py": "x = 1\n"}, "helpers.py: unit 'helpers' is in no layer"),
])
def test_a_break_of_each_rule_is_reported(tmp_path, rule, files, says):
    found = check_layers(_fake(tmp_path, files))
    assert any(says in line for line in found.get(rule, [])), found


def test_a_listed_cycle_edge_that_is_gone_is_reported(tmp_path):
    found = check_layers(_fake(tmp_path, {}), known_cycle_edges={("bench", "tools"): "bench/replay.py imports tools"})
    assert found == {"cycle": ["known cycle edge bench -> tools is gone: remove it from the list"]}
