"""Surveys out to the rig: WITS record 07 (survey / directional), one per accepted survey.

Destinations (cli.md ``--wits-out DEST``): ``tcp:HOST:PORT`` (a client of the rig's WITS
listener) and ``serial:DEVICE[:BAUD]`` (pyserial). Items (``transports.wits.items``): date and
time (UTC), survey MD, inclination, azimuth (corrected: true), magnetic and gravity toolface; an
item whose value is not known (an MD where the depth feed had none, toolface near vertical) is
left out rather than sent as a number that is not one.
"""

from __future__ import annotations

import datetime as dt
import math
import socket
from dataclasses import dataclass
from typing import Any, Protocol

from transports.errors import TransportError
from transports.wits import items
from transports.wits.level0 import encode
from transports.wits.transport import DEFAULT_BAUD


@dataclass(frozen=True)
class SurveyValues:
    """What record 07 carries: ``t_utc_s`` Unix seconds; depth m; angles deg (azimuth true)."""

    t_utc_s: float
    md_m: float
    inc_deg: float
    azi_true_deg: float
    mtf_deg: float
    gtf_deg: float


def survey_record(s: SurveyValues) -> bytes:
    """Record 07 as WITS Level 0 bytes (CR LF lines)."""
    when = dt.datetime.fromtimestamp(round(s.t_utc_s), tz=dt.UTC)
    values: dict[int, str] = {
        items.SURVEY_DATE: when.strftime("%y%m%d"),
        items.SURVEY_TIME: when.strftime("%H%M%S"),
    }
    for item, x, fmt in (
        (items.SURVEY_DEPTH_MEAS, s.md_m, "{:.2f}"),
        (items.SURVEY_INC, s.inc_deg, "{:.2f}"),
        (items.SURVEY_AZI_CORRECTED, s.azi_true_deg, "{:.2f}"),
        (items.SURVEY_MTF, s.mtf_deg, "{:.1f}"),
        (items.SURVEY_GTF, s.gtf_deg, "{:.1f}"),
    ):
        if math.isfinite(x):
            values[item] = fmt.format(x)
    return encode(items.SURVEY, values)


class Destination(Protocol):
    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...


class TcpDestination:
    """A client of the rig's WITS listener."""

    def __init__(self, host: str, port: int) -> None:
        try:
            self.sock = socket.create_connection((host, port), timeout=5.0)
        except OSError as exc:
            raise TransportError(f"--wits-out tcp:{host}:{port}: {exc.strerror or exc}") from None

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def close(self) -> None:
        self.sock.close()


class SerialDestination:
    """A serial line to the rig, through pyserial."""

    def __init__(self, device: str, baud: int) -> None:
        import serial  # noqa: PLC0415 - pyserial only for a serial destination

        try:
            self.port: Any = serial.serial_for_url(device, baudrate=baud, timeout=1.0)
        except (serial.SerialException, ValueError) as exc:
            raise TransportError(f"--wits-out serial:{device}: {exc}") from None

    def send(self, data: bytes) -> None:
        self.port.write(data)
        self.port.flush()

    def close(self) -> None:
        self.port.close()


def open_destination(spec: str) -> Destination:
    """``tcp:HOST:PORT`` or ``serial:DEVICE[:BAUD]``."""
    kind, _, where = spec.partition(":")
    if kind == "tcp":
        host, _, port = where.rpartition(":")
        if host and port.isdigit():
            return TcpDestination(host, int(port))
    elif kind == "serial":
        device, _, baud = where.rpartition(":")
        if not baud.isdigit():
            device, baud = where, str(DEFAULT_BAUD)
        if device:
            return SerialDestination(device, int(baud))
    raise TransportError(f"--wits-out {spec}: expected tcp:HOST:PORT or serial:DEVICE[:BAUD]")
