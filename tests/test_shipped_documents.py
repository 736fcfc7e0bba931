"""What the repository carries for its tests and users is the shared folder's, byte for byte.

The public test data (``tests/data``) is a copy of ``../shared/data``, the documents the project
cites (``docs``) are copies of ``../shared/spec``. The comparisons run where
that folder is beside the checkout (the project's own machines, CI) and skips, saying why, in a
clone alone: the copies are then all there is, and the tests read them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import DATA, DOCS, SHARED

PUBLIC_DATA = ("imu_tk/xsens_acc.mat", "iscwsa/iscwsa1_mwd_rev5.json")


def _shared(folder: str) -> Path:
    path = SHARED / folder
    if not path.is_dir():
        pytest.skip(f"{path} is not beside the checkout: nothing to compare the copies with")
    return path


@pytest.mark.parametrize("name", PUBLIC_DATA)
def test_public_data_is_the_shared_copy(name: str) -> None:
    assert (DATA / name).read_bytes() == (_shared("data") / name).read_bytes()


def test_every_shared_data_file_is_carried() -> None:
    shared = _shared("data")
    files = {str(p.relative_to(shared)) for p in shared.rglob("*") if p.is_file()}
    assert files - {"README.md"} == set(PUBLIC_DATA)


def _spec_names() -> list[str]:
    # docs/project/ holds what the project writes itself (the WITS items it uses): no copy
    return sorted(p.name for p in DOCS.iterdir() if p.is_file() and p.name != "README.md")


def test_docs_carry_the_cited_documents() -> None:
    cited = {
        "conventions.md",
        "can.md",
        "mudpulse.md",
        "bench-csv.md",
        "cli.md",
        "rig.md",
        "mwd.dbc",
    }
    assert cited <= set(_spec_names())


@pytest.mark.parametrize("name", _spec_names())
def test_docs_are_the_shared_specs(name: str) -> None:
    assert (DOCS / name).read_bytes() == (_shared("spec") / name).read_bytes()


def test_every_shared_spec_is_carried() -> None:
    shared = _shared("spec")
    assert sorted(p.name for p in shared.iterdir() if p.is_file()) == _spec_names()
