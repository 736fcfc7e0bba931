"""Stages talk through typed fields, not string-keyed bags: the run's context, each stream's
state, the batches and the survey record are dataclasses of named, typed fields, and an event's
kind is an ``EventKind`` in every comparison (pipeline/ and transports/ are read as text and as
syntax trees, as tests/test_project.py reads the project for its other promises)."""

from __future__ import annotations

import ast
import dataclasses
import json
import re
import typing
from typing import Any

import pytest

from pipeline.runtime import RunContext, StreamBatch, StreamState, Survey
from tests.conftest import ROOT
from transports.decode import Event, EventKind

SOURCES = sorted(p for d in ("pipeline", "transports") for p in (ROOT / d).rglob("*.py"))

# the bags stages once talked through: RunContext.options, StreamState.data, StreamBatch.extra
# (and Survey.extra); ``.data[`` of a frame block (its payload bytes) and a calibration's
# ``extra`` (the calibration file's own metadata) are not bags and do not match
BAGS = re.compile(
    r"options\[|\.options\b|\bstate\.data\b|\.data\[\s*[\"']|\.extra\[|\b(batch|survey|s)\.extra\b"
)
KINDS = {k.value for k in EventKind}


@pytest.mark.parametrize("cls", [RunContext, StreamState, StreamBatch, Survey])
def test_the_runtime_s_records_have_typed_fields_only(cls: type[Any]) -> None:
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        assert f.name not in ("options", "data", "extra"), f"{cls.__name__}.{f.name}"
        assert hints[f.name] is not Any, f"{cls.__name__}.{f.name}"
        assert hints[f.name] != dict[str, Any], f"{cls.__name__}.{f.name} is a bag"


def test_no_string_keyed_bag_is_left() -> None:
    found = [
        f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
        for path in SOURCES
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if BAGS.search(line)
    ]
    assert found == []


def _kind_names(tree: ast.AST) -> set[str]:
    """Names bound to an event's kind (``kind = e.kind``)."""
    return {
        t.id
        for node in ast.walk(tree)
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Attribute)
        if node.value.attr == "kind"
        for t in node.targets
        if isinstance(t, ast.Name)
    }


def _strings(node: ast.AST) -> set[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return {node.value}
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return {s for e in node.elts for s in _strings(e)}
    return set()


def _is_kind(node: ast.AST, names: set[str]) -> bool:
    return (isinstance(node, ast.Attribute) and node.attr == "kind") or (
        isinstance(node, ast.Name) and node.id in names
    )


def _string_kind_compares(tree: ast.AST) -> list[ast.Compare]:
    """Comparisons of an event's kind with an event kind's text."""
    names = _kind_names(tree)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            strings = set().union(*(_strings(s) for s in sides))
            if any(_is_kind(s, names) for s in sides) and strings & KINDS:
                found.append(node)
    return found


def test_event_kinds_are_never_compared_as_strings() -> None:
    """``e.kind == "warning"`` (or ``in ("tool", "rate")``) is gone: ``EventKind`` members only.
    A ``.kind`` compared with a string that is no event kind (an alert's ``"judgement"``, a
    triad's ``"accel"``) is another kind of kind and does not count."""
    found = [
        f"{path.relative_to(ROOT)}:{node.lineno}: {ast.unparse(node)}"
        for path in SOURCES
        for node in _string_kind_compares(ast.parse(path.read_text()))
    ]
    assert found == []


def test_event_kinds_read_as_their_text() -> None:
    """A ``StrEnum``: every line and JSON document shows the kind as before."""
    e = Event(1.5, EventKind.WARNING, "w")
    assert f"{e.kind}: {e.text}" == "warning: w"
    assert json.dumps({"kind": e.kind}) == '{"kind": "warning"}'
    assert EventKind("alert") is EventKind.ALERT


def test_the_checks_find_what_they_look_for() -> None:
    """The two checks above are not blind: the old forms match."""
    old = [
        'smooth = ctx.options.get("smooth")',
        'tracker = state.data["drift"]',
        'rows = batch.extra.get("attitude")',
        's.extra["nis"]',
    ]
    assert all(BAGS.search(line) for line in old)
    code = 'if e.kind in ("tool", "rate"):\n    pass\nkind = e.kind\nx = kind == "alert"\n'
    assert len(_string_kind_compares(ast.parse(code))) == 2
    assert _string_kind_compares(ast.parse('x = alert.kind == "judgement"')) == []
