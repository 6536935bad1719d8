"""The package layout stays true: imports run one way between the layers (docs/ARCHITECTURE.md).

common <- planning <- mission <- mavlink <- telemetry <- operations <- cli: a module may import its
own layer and the layers before it. The simulator (sitl_stub) may import common, mission, mavlink
and telemetry, never planning or operations; rover_planner never imports sitl_stub. Planning is the
pure core: no sockets, files, logs or printing. Every import counts, those under TYPE_CHECKING and
inside functions too.
"""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import REPO

LAYERS = ("common", "planning", "mission", "mavlink", "telemetry", "operations", "cli")
STUB_MAY_USE = frozenset({"common", "mission", "mavlink", "telemetry"})
# What would make the core do I/O: a link, a log, a file format, a process, a thread.
NOT_IN_PLANNING = frozenset({"socket", "pymavlink", "mcap", "yaml", "PIL", "matplotlib", "subprocess", "threading"})


def imported(tree: ast.Module) -> list[str]:
    """Every module an import statement in `tree` names (`from rover_planner import mission` names
    rover_planner.mission, as the layer it takes)."""
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            bare = node.module in ("rover_planner", "sitl_stub")
            names += [f"{node.module}.{a.name}" for a in node.names] if bare else [node.module]
    return names


def violations(path: str, source: str) -> list[str]:
    """What the module at `path` (relative to the repository) imports against the rules."""
    parts = Path(path).with_suffix("").parts
    tree = ast.parse(source, path)
    found = [f"{path}:{n.lineno}: a relative import (write it absolute, so the layer is named)"
             for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level]
    if parts[0] == "rover_planner":
        if len(parts) == 2 and parts[1] not in ("__init__", "__main__"):
            return [f"{path}: a module outside the layers ({', '.join(LAYERS)})"]
        layer = parts[1] if len(parts) > 2 else "cli"  # the package's own __init__/__main__ start the CLI
        for name in imported(tree):
            top, _, rest = name.partition(".")
            sub = rest.split(".")[0]
            if top == "sitl_stub":
                found.append(f"{path}: imports {name} (the simulator is a separate program)")
            elif top == "rover_planner" and sub in LAYERS and LAYERS.index(sub) > LAYERS.index(layer):
                found.append(f"{path}: {layer} imports {name} from the later layer {sub}")
            elif layer == "planning" and top in NOT_IN_PLANNING:
                found.append(f"{path}: the pure core imports {name}")
        if layer == "planning":
            found += [f"{path}:{n.lineno}: the pure core calls {n.func.id}()" for n in ast.walk(tree)
                      if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in ("print", "open")]
    elif parts[0] == "sitl_stub":
        for name in imported(tree):
            top, _, rest = name.partition(".")
            sub = rest.split(".")[0]
            if top == "rover_planner" and sub in LAYERS and sub not in STUB_MAY_USE:
                found.append(f"{path}: the simulator imports {name} (it may use {', '.join(sorted(STUB_MAY_USE))})")
    return found


def modules() -> list[Path]:
    return sorted(p for pkg in ("rover_planner", "sitl_stub") for p in (REPO / pkg).rglob("*.py"))


def test_every_import_runs_one_way_between_the_layers() -> None:
    found = modules()
    assert len(found) > 50, f"only {len(found)} modules under {REPO}: the scan is looking in the wrong place"
    wrong = [v for p in found for v in violations(p.relative_to(REPO).as_posix(), p.read_text())]
    assert not wrong, "\n".join(wrong)


def test_every_layer_is_a_package_that_says_what_it_may_import() -> None:
    for layer in LAYERS:
        doc = ast.get_docstring(ast.parse((REPO / "rover_planner" / layer / "__init__.py").read_text())) or ""
        assert "May import:" in doc, f"rover_planner/{layer}/__init__.py does not say what it may import"
    architecture = (REPO / "docs" / "ARCHITECTURE.md").read_text()
    assert all(f"`{layer}/`" in architecture for layer in LAYERS), "docs/ARCHITECTURE.md misses a layer"


def test_the_rules_catch_what_breaks_them() -> None:
    assert violations("rover_planner/planning/x.py", "from rover_planner.mission.schema import Mission") == [
        "rover_planner/planning/x.py: planning imports rover_planner.mission.schema from the later layer mission"]
    assert violations("rover_planner/mission/x.py", "def f():\n    from rover_planner.operations import drive")
    assert violations("rover_planner/mavlink/x.py", "from rover_planner import telemetry")
    assert violations("rover_planner/planning/x.py", "import socket")
    assert violations("rover_planner/planning/x.py", "print('hi')")
    assert violations("rover_planner/telemetry/x.py", "import sitl_stub.sim")
    assert violations("rover_planner/helpers.py", "")
    assert violations("rover_planner/planning/x.py", "from ..mission import schema")
    assert violations("sitl_stub/x.py", "from rover_planner.planning.grid import GridMap")
    assert violations("sitl_stub/x.py", "from rover_planner.operations.drive import drive")
    # What is allowed stays allowed: earlier layers, the layer itself, the simulator's shared layers.
    assert not violations("rover_planner/cli/x.py", "from rover_planner.operations.drive import drive")
    assert not violations("rover_planner/mission/x.py", "from rover_planner.mission.geo import GeoPoint\n"
                                                        "from rover_planner.planning.grid import GridMap")
    assert not violations("sitl_stub/x.py", "from rover_planner.telemetry.recorder import Recorder")
