"""The rooms of the project and the doors between them.

Imports go pipeline -> transports -> estimators, never back up. Inside each layer, every
subpackage (a room) has a front door, its ``__init__`` with ``__all__``: what other rooms may
use. This test states which room may import which (``ALLOWED``) and fails on an edge that is not
in the table, and on a name taken from another room that its ``__all__`` does not list. A new
edge is a design decision: add it here, in the same commit, with the reason.

The rooms are read from the source (ast), so nothing is imported to check them.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

from tests.conftest import ROOT

LAYERS = ("estimators", "transports", "pipeline")

# the layers' top-level modules are rooms of their own (``pipeline.messages`` ...): each module's
# ``__all__`` is its front door; the subpackages' front doors are their ``__init__``
ROOMS = (
    "estimators.errors",
    "estimators.core",
    "estimators.bench",
    "estimators.drift",
    "estimators.doctor",
    "estimators.uncertainty",
    "transports.can",
    "transports.mcap",
    "transports.mudpulse",
    "transports.zenoh",
    "transports.testing",
    "transports.wits",
    "transports",  # the layer's core: base, decode, unparsed, frame_json, errors
    "pipeline.errors",
    "pipeline.messages",
    "pipeline.progress",
    "pipeline.geomag",
    "pipeline.cliargs",
    "pipeline.wells",
    "pipeline.cli",
    "pipeline.__main__",
    "pipeline.files",
    "pipeline.reports",
    "pipeline.sim",
    "pipeline.runtime",
    "pipeline.commands",
    "pipeline",  # the package itself: __version__
)

E_CORE = {"estimators.core", "estimators.errors"}
T_CORE = {"transports", *E_CORE}

ALLOWED: dict[str, set[str]] = {
    "estimators.errors": set(),
    "estimators.core": {"estimators.errors"},
    "estimators.bench": E_CORE,
    "estimators.drift": E_CORE,
    "estimators.doctor": {*E_CORE, "estimators.drift"},  # the tracker's history is evidence
    # the tracker's sigmas come in as plain arrays: no edge to estimators.drift
    "estimators.uncertainty": E_CORE,
    "transports": E_CORE,
    "transports.can": T_CORE,
    "transports.mcap": T_CORE,
    "transports.mudpulse": T_CORE,
    "transports.zenoh": T_CORE,
    "transports.testing": T_CORE,
    "transports.wits": T_CORE,
    "pipeline": set(),
    "pipeline.errors": {"estimators.errors"},
    "pipeline.messages": set(),
    # the progress line of every long command: stderr alone, imports nothing of the project
    "pipeline.progress": set(),
    "pipeline.geomag": E_CORE,
    # the drift tracker's optional states and their priors, named in --soft-iron's and
    # --reference-offsets' help and turned into its TrackerConfig (replay, monitor)
    "pipeline.cliargs": {*E_CORE, "estimators.drift", "pipeline.geomag"},
    # what uncertainty and clearance share: a well file under a named model; the drift
    # tracker's names and units for its sigma columns (the tool's own model)
    "pipeline.wells": {
        *E_CORE,
        "estimators.uncertainty",
        "estimators.drift",
        "pipeline.cliargs",
        "pipeline.files",
    },
    "pipeline.cli": {"estimators.errors", "pipeline"},  # commands by name (importlib) only
    "pipeline.__main__": {"pipeline.cli"},
    "pipeline.files": {*E_CORE, "pipeline.errors", "pipeline.messages"},
    "pipeline.reports": {*E_CORE, "estimators.bench", "estimators.doctor"},
    "pipeline.sim": {
        *T_CORE,
        "transports.can",  # the simulated tool writes what its bus carries
        "transports.mcap",
        "transports.mudpulse",
        "transports.wits",  # the simulated rig writes and serves its depth feed
        "pipeline.files",
        "pipeline.geomag",
        "pipeline.messages",
    },
    "pipeline.runtime": {
        *T_CORE,
        "estimators.drift",
        "estimators.doctor",
        # the clearance stage: the error models station by station, separation from offsets
        "estimators.uncertainty",
        "transports.can",
        "transports.mcap",
        "transports.wits",  # surveys out to the rig as WITS record 07 (the --wits-out sink)
        "pipeline",
        "pipeline.errors",
        "pipeline.files",
        "pipeline.messages",
    },
    # commands wire every room together; nothing imports them
    "pipeline.commands": {
        r for r in ROOMS if r not in ("pipeline.commands", "pipeline.cli", "pipeline.__main__")
    },
}


def room_of(module: str) -> str | None:
    for room in ROOMS:
        if module == room or module.startswith(room + "."):
            return room
    return None


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _room_file(room: str) -> Path:
    base = ROOT / room.replace(".", "/")
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def front_door(room: str) -> set[str]:
    """The names a room's ``__all__`` lists, read without importing it."""
    tree = ast.parse(_room_file(room).read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        elif isinstance(node, ast.AnnAssign) and node.value is not None:
            targets, value = [node.target], node.value
        else:
            continue
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
            return {str(v) for v in ast.literal_eval(value)}
    return set()


def _imports() -> list[tuple[str, str, str, str]]:
    """(importing module, imported module, name or '*', where) of every project import."""
    out = []
    for layer in LAYERS:
        for path in (ROOT / layer).rglob("*.py"):
            mod = _module_name(path)
            for node in ast.walk(ast.parse(path.read_text())):
                where = f"{path.relative_to(ROOT)}:{getattr(node, 'lineno', 0)}"
                if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    if node.module.split(".")[0] in LAYERS:
                        out += [(mod, node.module, a.name, where) for a in node.names]
                elif isinstance(node, ast.Import):
                    out += [
                        (mod, a.name, "*", where)
                        for a in node.names
                        if a.name.split(".")[0] in LAYERS
                    ]
    return out


IMPORTS = _imports()


def test_every_module_is_in_a_room_and_every_room_has_a_front_door() -> None:
    for mod, *_ in IMPORTS:
        assert room_of(mod) is not None, mod
    for room in ROOMS:
        assert _room_file(room).exists(), room
        if room != "pipeline.__main__":
            text = _room_file(room).read_text()
            assert "__all__" in text, f"{room} has no __all__"
            assert ast.get_docstring(ast.parse(text)), f"{room}'s front door says nothing"


def test_imports_between_rooms_follow_the_table() -> None:
    bad = []
    for mod, target, _, where in IMPORTS:
        a, b = room_of(mod), room_of(target)
        assert a is not None
        if b is None:
            bad.append(f"{where}: {target} is in no room")
        elif a != b and b not in ALLOWED[a]:
            bad.append(f"{where}: {a} -> {b} is not an allowed edge")
    assert not bad, "\n".join(bad)


def test_names_taken_from_another_room_are_in_its_front_door() -> None:
    doors = {room: front_door(room) for room in ROOMS}
    bad = []
    for mod, target, name, where in IMPORTS:
        a, b = room_of(mod), room_of(target)
        if a == b or b is None:
            continue
        if name == "*" or name not in doors[b]:
            bad.append(f"{where}: {name} from {target} is not in {b}.__all__")
    assert not bad, "\n".join(bad)


def test_front_doors_list_only_what_they_hold() -> None:
    """Every name in a front door's ``__all__`` is defined or imported there."""
    for room in ROOMS:
        tree = ast.parse(_room_file(room).read_text())
        held: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                held |= {a.asname or a.name for a in node.names}
            elif isinstance(node, ast.FunctionDef | ast.ClassDef):
                held.add(node.name)
            elif isinstance(node, ast.Assign):
                held |= {t.id for t in node.targets if isinstance(t, ast.Name)}
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                held.add(node.target.id)
        missing = front_door(room) - held
        assert not missing, f"{room}.__all__ names {sorted(missing)}, which it does not hold"


def test_the_layers_go_one_way() -> None:
    order = {layer: k for k, layer in enumerate(LAYERS)}  # estimators 0 < transports < pipeline
    for mod, target, _, where in IMPORTS:
        lo, hi = order[mod.split(".")[0]], order[target.split(".")[0]]
        assert hi <= lo, f"{where}: {mod} imports {target}, a layer above it"


@pytest.mark.parametrize(
    ("importer", "target"),
    [
        ("estimators.core", "estimators.drift"),
        ("estimators.drift", "estimators.doctor"),
        ("transports.can", "pipeline.runtime"),
        ("pipeline.runtime", "pipeline.commands"),
        ("pipeline.sim", "pipeline.runtime"),
    ],
)
def test_the_table_refuses_edges_that_would_break_the_design(importer: str, target: str) -> None:
    assert target not in ALLOWED[importer]


def test_nothing_imports_the_commands() -> None:
    users = defaultdict(list)
    for mod, target, _, where in IMPORTS:
        if room_of(target) == "pipeline.commands" and room_of(mod) != "pipeline.commands":
            users[target].append(where)
    assert not users, dict(users)
    within = [
        where
        for mod, target, _, where in IMPORTS
        if room_of(mod) == room_of(target) == "pipeline.commands" and mod != target
    ]
    assert not within, f"one command imports another: {within}"


def test_no_module_imports_its_own_front_door() -> None:
    """Inside a room, names come from the module that defines them: a module importing its own
    room's ``__init__`` is a cycle waiting for the next name added to the front door."""
    doors = {room: front_door(room) for room in ROOMS}
    bad = [
        where
        for mod, target, name, where in IMPORTS
        if target == room_of(mod) != mod and name in doors[target]
    ]
    assert not bad, bad
