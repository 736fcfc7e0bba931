"""The rig's WITS Level 0 link (rig.md): depth in, surveys out.

Owns the dictionary items used (``items``, from the WITS dictionary), the Level 0 records
parsed line by line and written (``level0``), the depth feed's decoder (``depth_decoder``: record
01 to depth readings, problems by line), the feed's media (``transport``: a recording file, a
TCP client of the rig's server, a serial line), a tool source with the feed beside it
(``with_depth``) and record 07 out (``survey_out``). Imports the transports core.
"""

from transports.wits.depth_decoder import (
    CHANNEL,
    WitsDepthDecoder,
    depth_reading,
    depth_record,
    record_time_s,
)
from transports.wits.items import FT_M
from transports.wits.level0 import Level0Parser, LineProblem, WitsRecord, encode
from transports.wits.survey_out import SurveyValues, open_destination, survey_record
from transports.wits.transport import (
    STREAM,
    Clock,
    WitsFileTransport,
    WitsSerialTransport,
    WitsTcpTransport,
    open_depth,
)
from transports.wits.with_depth import WithDepth

__all__ = [
    "CHANNEL",
    "FT_M",
    "STREAM",
    "Clock",
    "Level0Parser",
    "LineProblem",
    "SurveyValues",
    "WithDepth",
    "WitsDepthDecoder",
    "WitsFileTransport",
    "WitsRecord",
    "WitsSerialTransport",
    "WitsTcpTransport",
    "depth_reading",
    "depth_record",
    "encode",
    "open_depth",
    "open_destination",
    "record_time_s",
    "survey_record",
]
