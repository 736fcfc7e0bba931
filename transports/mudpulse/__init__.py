"""Mud-pulse telemetry (mudpulse.md): the codec, the surface decoder and the pipeline stage.

Layers, each a module: ``crc`` (CRC-8/SMBUS over nibbles), ``frames`` (fields <-> nibbles),
``timing`` (nibbles <-> leading-edge times, the frame assembler), ``waveform`` (pulse times ->
standpipe pressure, for the simulated tool), ``detect`` (pressure -> leading-edge times),
``decoder`` (pressure -> frames, streaming), ``stage`` (frame JSON -> station readings and
events, registered for the ``mudpulse/`` channels).

Encode: ``encode_frame`` -> ``pulse_train`` -> ``synthesize_pressure``.
Decode: ``MudpulseDecoder.push`` / ``decode_pressure`` (pressure) or ``decode_pulse_times``.
"""

from transports.mudpulse.detect import DetectorConfig, PulseDetector, detect_pulses
from transports.mudpulse.frame_decoder import MudpulseStage
from transports.mudpulse.frames import FRAME_TYPES, encode_frame, parse_frame
from transports.mudpulse.surface_decoder import MudpulseDecoder, decode_pressure
from transports.mudpulse.timing import FrameAssembler, decode_pulse_times, pulse_train
from transports.mudpulse.waveform import PressureSpec, PumpingPeriod, synthesize_pressure

__all__ = [
    "FRAME_TYPES",
    "DetectorConfig",
    "FrameAssembler",
    "MudpulseDecoder",
    "MudpulseStage",
    "PressureSpec",
    "PulseDetector",
    "PumpingPeriod",
    "decode_pressure",
    "decode_pulse_times",
    "detect_pulses",
    "encode_frame",
    "parse_frame",
    "pulse_train",
    "synthesize_pressure",
]
