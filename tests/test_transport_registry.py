"""The table of transports and decoders: every name resolves, and a module is imported when its
name is first used, not before (checked in fresh interpreters through ``sys.modules``)."""

from __future__ import annotations

import functools
import importlib
import inspect
import subprocess
import sys
import typing
from typing import Any

import pytest

from tests.conftest import ROOT
from tests.imported_modules import HEAVY, modules_after, within
from transports import registry
from transports.base import Transport, open_transport, register
from transports.can.logs import LOG_SUFFIXES, CanLogTransport
from transports.errors import TransportError
from transports.registry import Kind
from transports.unparsed import CHANNEL, UnparsedDecoder

MCAP = ROOT / "recordings/healthy/run.mcap"
LOG = ROOT / "recordings/short-dump/run.log"
MEDIA = ("transports.can", "transports.mcap", "transports.mudpulse", "transports.zenoh")


def _read_all(spec: str) -> str:
    return (
        "from transports.base import open_transport\n"
        f"with open_transport({spec!r}) as t:\n"
        "    while not t.at_end:\n"
        "        t.receive_batch(65536)\n"
    )


def test_importing_the_layer_imports_no_medium() -> None:
    got = modules_after("import transports")
    assert not within(got, *MEDIA, "can", "cantools", "mcap", "zenoh", "scipy")
    assert "transports.registry" in got


def test_opening_an_mcap_file_imports_neither_python_can_nor_zenoh() -> None:
    got = modules_after(_read_all(str(MCAP)))
    assert "transports.mcap.source" in got  # the check below would see an import
    assert not within(got, *HEAVY, "can", "cantools", "zenoh", "transports.can", "transports.zenoh")


def test_a_can_log_imports_python_can_but_none_of_its_buses_and_a_bus_imports_its_own() -> None:
    log = modules_after(_read_all(str(LOG)))
    assert {"can", "transports.can.logs"} <= log
    assert not within(log, "can.interfaces.", "zenoh", "transports.mcap.source")
    bus = modules_after(
        "from transports.base import open_transport\nopen_transport('can:virtual:x').close()"
    )
    assert within(bus, "can.interfaces.") == {"can.interfaces.virtual"}


def test_naming_a_channel_imports_nothing_until_a_decoder_is_made() -> None:
    got = modules_after(
        "from transports.decode import decoder_key\n"
        "assert decoder_key('mudpulse/survey') == 'mudpulse/'\n"
    )
    assert not within(got, "transports.mudpulse")
    made = modules_after(
        "from transports.decode import decoder_for\n"
        "made = decoder_for('mudpulse/survey', 'rig1/7', t0_s=0.0)\n"
        "assert type(made).__name__ == 'MudpulseStage'\n"
    )
    assert "transports.mudpulse.frame_decoder" in made
    assert not within(made, "transports.mudpulse.detect", "transports.mudpulse.waveform", "scipy")


@pytest.mark.parametrize("key", sorted(registry.PLUGINS), ids=" ".join)
def test_every_registered_name_resolves_to_what_its_kind_needs(key: tuple[Kind, str]) -> None:
    kind, name = key
    module, attr = registry.PLUGINS[key]
    obj: Any = registry.load(kind, name)
    assert obj == functools.reduce(getattr, attr.split("."), importlib.import_module(module))
    assert obj.__module__ == module
    if kind == "decoder":
        decoder = obj(name, t0_s=0.0)
        assert callable(decoder.decode)
        assert callable(decoder.flush)
    elif inspect.isclass(obj):
        assert issubclass(obj, Transport)
    else:
        assert issubclass(typing.get_type_hints(obj)["return"], Transport)


def test_the_table_opens_every_log_format_the_reader_reads() -> None:
    log_reader = ("transports.can.logs", "CanLogTransport")
    logs = {n for (k, n), target in registry.PLUGINS.items() if target == log_reader}
    assert logs == set(LOG_SUFFIXES)
    assert registry.load("suffix", ".log") is CanLogTransport
    assert registry.load("decoder", CHANNEL) is UnparsedDecoder


def test_an_unknown_spec_lists_what_the_table_holds() -> None:
    """The message as it was when the package imported every transport to fill the table
    (with the rig's WITS feed, issue 13, among them)."""
    code = (
        "from transports.base import open_transport\n"
        "try:\n    open_transport('nosuch:thing')\nexcept Exception as e:\n    print(e)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert r.stdout.strip() == (
        "no transport for 'nosuch:thing' (known: can:..., memory:..., wits:..., zenoh:...; or a "
        "recording file with suffix .asc, .blf, .csv, .db, .gz, .log, .mcap, .mf4, .trc, .wits)"
    )


def test_a_plugin_of_another_layer_joins_the_table() -> None:
    class Echo(Transport):
        def __init__(self, rest: str) -> None:
            self.rest = rest

        def receive(self, timeout_s: float | None = None) -> None:
            return None

    register("test-echo", suffixes=(".ECHO",))(Echo)
    try:
        opened = open_transport("test-echo:abc")
        assert isinstance(opened, Echo)
        assert opened.rest == "abc"
        by_file = open_transport("run.echo")
        assert isinstance(by_file, Echo)
        assert by_file.rest == "run.echo"
        assert registry.PLUGINS[("scheme", "test-echo")][0] == __name__
    finally:
        for key in (("scheme", "test-echo"), ("suffix", ".echo")):
            registry.PLUGINS.pop(key)
            registry._LOADED.pop(key)
    with pytest.raises(TransportError, match="no transport for 'test-echo:abc'"):
        open_transport("test-echo:abc")
