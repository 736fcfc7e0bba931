"""The README's layout section, made from the tree: every room with its front door's paragraph
and the modules it holds, each listed once.

    python -m tests.readme_layout        # prints the section, to paste into README.md

``tests/test_readme_layout.py`` fails when the README's section is not what this makes, so the
layout the README shows is the one the tree has.
"""

from __future__ import annotations

import ast
import re
import textwrap
from pathlib import Path

from tests.test_architecture import ALLOWED, LAYERS, ROOMS, room_of

ROOT = Path(__file__).resolve().parent.parent
HEADING = "## Layout"

LAYER_TEXT = {
    "estimators": "pure maths on numpy arrays, no I/O, vectorised over samples and stations",
    "transports": "everything that moves bytes: CAN buses and logs, mud-pulse, Zenoh, MCAP",
    "pipeline": "the runtime that wires a source through the estimators into sinks, the "
    "simulated tool, and the `pipeline` command",
}


def _docstring(path: Path) -> str:
    return ast.get_docstring(ast.parse(path.read_text())) or ""


def _room_path(room: str) -> Path:
    base = ROOT / room.replace(".", "/")
    return base if base.is_dir() else base.with_suffix(".py")


def _modules(room: str) -> list[str]:
    """The room's modules (``stages/chains`` for a nested package's), its front door left out."""
    base = _room_path(room)
    if base.is_file():
        return []
    out = []
    for path in sorted(base.rglob("*.py")):
        mod = ".".join(path.relative_to(ROOT).with_suffix("").parts)
        if path.name == "__init__.py" or room_of(mod) != room:
            continue
        out.append(str(path.relative_to(base).with_suffix("")))
    return out


def _markdown(text: str) -> str:
    """A docstring's reST roles and double backticks as Markdown code."""
    return re.sub(r":(?:mod|class|func|data|meth):`([^`]+)`", r"`\1`", text).replace("``", "`")


def _paragraph(text: str) -> str:
    return "\n".join(textwrap.wrap(" ".join(text.split()), width=100, break_on_hyphens=False))


def _paragraphs(text: str) -> list[str]:
    out: list[str] = []
    for part in _markdown(text).split("\n\n"):
        out += ["", _paragraph(part)]
    return out[1:]


def layout_section() -> str:
    lines = [
        HEADING,
        "",
        _paragraph(
            "Imports go `pipeline -> transports -> estimators`, never back up. Each subpackage "
            "is a room with a front door: its `__init__.py` (for a top-level module, the module "
            "itself) lists in `__all__` what other rooms may use, and says what the room owns "
            "and what it imports. `tests/test_architecture.py` states which room may import "
            "which and fails on a new edge; this section is made from the tree by "
            "`python -m tests.readme_layout`, and a test keeps it so."
        ),
    ]
    for layer in LAYERS:
        lines += ["", f"### `{layer}/`: {LAYER_TEXT[layer]}"]
        rooms = [r for r in ROOMS if r.split(".")[0] == layer and r != "pipeline.__main__"]
        # the layer's own core first, then its top-level modules, then its subpackages
        rooms.sort(key=lambda r: (r != layer, _room_path(r).is_dir(), ROOMS.index(r)))
        for room in rooms:
            path = _room_path(room)
            rel = path.relative_to(ROOT)
            name = f"{rel}/" if path.is_dir() else str(rel)
            doc = _docstring(path / "__init__.py" if path.is_dir() else path)
            deps = sorted(ALLOWED[room])
            mods = _modules(room)
            lines += ["", f"**`{name}`**", ""]
            lines += _paragraphs(doc.split("\n\n")[0] if not path.is_dir() else doc)
            if mods:
                lines += ["", _paragraph("Modules: " + ", ".join(f"`{m}`" for m in mods) + ".")]
            lines += [
                "",
                _paragraph(
                    "May import: "
                    + (", ".join(f"`{d}`" for d in deps) if deps else "nothing")
                    + "."
                ),
            ]
    return "\n".join(lines) + "\n"


def readme_section(text: str) -> str:
    start = text.index(HEADING + "\n")
    end = text.find("\n## ", start + len(HEADING))
    return text[start : end if end >= 0 else len(text)]


if __name__ == "__main__":
    print(layout_section(), end="")
