"""Mud-pulse telemetry (mudpulse.md): the codec, the surface decoder and the frame decoder.

Layers, each a module: ``crc`` (CRC-8/SMBUS over nibbles), ``frames`` (fields <-> nibbles),
``timing`` (nibbles <-> leading-edge times, the frame assembler), ``waveform`` (pulse times ->
standpipe pressure, for the simulated tool), ``detect`` (pressure -> leading-edge times),
``surface_decoder`` (pressure -> frames, streaming), ``frame_decoder`` (frame JSON -> station
readings and events, the runtime's decoder for the ``mudpulse/`` channels), ``pressurefile``
(pressure records on disk). Imports the transports core and :mod:`estimators.core`.

Encode: ``encode_frame`` -> ``pulse_train`` -> ``synthesize_pressure``.
Decode: ``MudpulseDecoder.push`` / ``decode_pressure`` (pressure) or ``decode_pulse_times``.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from transports.mudpulse.frame_decoder import MudpulseStage
from transports.mudpulse.frames import (
    FRAME_TYPES,
    SURVEY_STATUS_OVERFLOW,
    SURVEY_STATUS_SHOCK,
    encode_frame,
    frame_json,
    parse_frame,
)
from transports.mudpulse.pressurefile import PressureRecord, load_pressure, load_pulse_times
from transports.mudpulse.timing import (
    SYNC_S,
    FrameAssembler,
    decode_pulse_times,
    frame_duration_s,
    pulse_train,
)

if TYPE_CHECKING:  # scipy's ndimage and interpolate: imported on first use, by what needs pressure
    from transports.mudpulse.detect import DetectorConfig, PulseDetector, detect_pulses
    from transports.mudpulse.surface_decoder import MudpulseDecoder, decode_pressure
    from transports.mudpulse.waveform import PressureSpec, PumpingPeriod, synthesize_pressure

_LAZY = {
    "DetectorConfig": "transports.mudpulse.detect",
    "PulseDetector": "transports.mudpulse.detect",
    "detect_pulses": "transports.mudpulse.detect",
    "MudpulseDecoder": "transports.mudpulse.surface_decoder",
    "decode_pressure": "transports.mudpulse.surface_decoder",
    "PressureSpec": "transports.mudpulse.waveform",
    "PumpingPeriod": "transports.mudpulse.waveform",
    "synthesize_pressure": "transports.mudpulse.waveform",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "FRAME_TYPES",
    "SURVEY_STATUS_OVERFLOW",
    "SURVEY_STATUS_SHOCK",
    "SYNC_S",
    "DetectorConfig",
    "FrameAssembler",
    "MudpulseDecoder",
    "MudpulseStage",
    "PressureRecord",
    "PressureSpec",
    "PulseDetector",
    "PumpingPeriod",
    "decode_pressure",
    "decode_pulse_times",
    "detect_pulses",
    "encode_frame",
    "frame_duration_s",
    "frame_json",
    "load_pressure",
    "load_pulse_times",
    "parse_frame",
    "pulse_train",
    "synthesize_pressure",
]
