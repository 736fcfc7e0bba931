"""The README's layout section is the one the tree makes (``python -m tests.readme_layout``)."""

from __future__ import annotations

from tests.conftest import ROOT
from tests.readme_layout import HEADING, layout_section, readme_section


def test_the_readme_layout_is_made_from_the_tree() -> None:
    text = (ROOT / "README.md").read_text()
    assert readme_section(text) == layout_section(), (
        "README.md's layout section is stale: paste `python -m tests.readme_layout` over it"
    )


def test_every_room_and_module_is_listed_once() -> None:
    section = layout_section()
    rooms = [line for line in section.splitlines() if line.startswith("**`")]
    assert len(rooms) == len(set(rooms))
    assert section.startswith(HEADING)
