"""The layers of docs/design.md hold: who may import whom, and one source for the link module.

The imports are read from the source (``ast``), and one check runs a fresh interpreter: a
firmware that imports only what it may cannot pull numpy in through a side door.
"""
import ast
import subprocess
import sys
from pathlib import Path

import pytest

from link_firmware.states import (
    ROWS,
    TRANSITIONS,
    InvalidTransition,
    Trigger,
    mermaid,
    next_state,
    table_markdown,
)

ROOT = Path(__file__).resolve().parent.parent
STDLIB = sys.stdlib_module_names


def _imports(path: Path) -> set[str]:
    """Top-level packages a module imports (relative imports resolved to its own package)."""
    tree = ast.parse(path.read_text(), str(path))
    own = path.relative_to(ROOT).parts[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            out.add(own if node.level else (node.module or "").split(".")[0])
    return out - {"__future__"}


def _modules(package: str, *, without: str | None = None) -> list[Path]:
    files = sorted((ROOT / package).rglob("*.py"))
    if without:
        files = [p for p in files if without not in p.relative_to(ROOT).parts]
    assert files, package
    return files


@pytest.mark.parametrize("package, allowed", [
    ("link_spec", set()),
    ("bus", {"cantools", "can"}),
])
def test_lower_layers_import_only_the_standard_library_and_their_own(package, allowed):
    for p in _modules(package):
        extra = _imports(p) - STDLIB - allowed - {package}
        assert not extra, f"{p.relative_to(ROOT)} imports {sorted(extra)}"


def test_the_firmware_imports_bus_and_link_spec_only_and_no_numerical_library():
    for p in _modules("link_firmware", without="sim"):
        extra = _imports(p) - STDLIB - {"bus", "link_spec", "link_firmware"}
        assert not extra, f"{p.relative_to(ROOT)} imports {sorted(extra)}"


def test_the_simulation_room_may_use_numpy_but_never_the_host():
    seen = set()
    for p in _modules("link_firmware"):
        got = _imports(p)
        seen |= got
        assert not got & {"host_planner", "chainfold"}, p
    assert "numpy" in seen  # (the world): the check above looks at the right files


def test_host_and_firmware_never_import_each_other():
    for p in _modules("host_planner"):
        assert "link_firmware" not in _imports(p), p
    for p in _modules("link_firmware"):
        assert "host_planner" not in _imports(p), p


def test_importing_the_firmware_loads_neither_numpy_nor_shapely():
    code = ("import sys, link_firmware, link_firmware.firmware, link_firmware.shell, "
            "link_firmware.hardware, link_firmware.testing; "
            "print(sorted(m for m in ('numpy', 'shapely', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    assert out.strip() == "[]"


def test_one_move_time_and_one_set_of_link_parameters():
    """The host and the hardware time moves with link_spec's law and parameters."""
    defs: dict[str, list[str]] = {}
    for package in ("bus", "link_spec", "link_firmware", "host_planner", "chainfold"):
        for p in _modules(package):
            for node in ast.parse(p.read_text()).body:  # module level
                if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and node.name in (
                        "move_time", "ActuatorParams", "LatchParams", "SensorParams",
                        "LinkModel"):
                    defs.setdefault(node.name, []).append(str(p.relative_to(ROOT)))
    assert defs == {"move_time": ["link_spec/__init__.py"],
                    "ActuatorParams": ["link_spec/__init__.py"],
                    "LatchParams": ["link_spec/__init__.py"],
                    "SensorParams": ["link_spec/__init__.py"]}
    import link_spec
    from host_planner.host import timing
    assert timing.move_time is link_spec.move_time and timing.LinkParams is link_spec.LinkParams


# ------------------------------------------------------------------------------------------
# the transition table
# ------------------------------------------------------------------------------------------
def test_the_table_refuses_what_it_does_not_list():
    from bus.protocol import State
    assert next_state(State.moving, Trigger.arrived) == State.settling
    with pytest.raises(InvalidTransition, match="arrived in state idle"):
        next_state(State.idle, Trigger.arrived)
    with pytest.raises(InvalidTransition, match="which of"):
        next_state(State.fault, Trigger.cleared)          # several: the firmware must choose
    with pytest.raises(InvalidTransition, match="from estopped to armed"):
        next_state(State.estopped, Trigger.cleared, State.armed)
    # ESTOP leads to estopped from every state in which events are handled, and only there
    assert {a for (a, t) in TRANSITIONS if t is Trigger.estop} == \
        set(State) - {State.boot, State.estopped}
    assert all(t in {r[1] for r in ROWS} for t in Trigger)


def test_docs_show_the_table_of_the_code():
    page = (ROOT / "docs" / "firmware.md").read_text()
    assert table_markdown() in page
    assert "```mermaid\n" + mermaid() + "\n```" in page
