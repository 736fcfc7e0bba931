"""WITSML 2.1 Trajectory files (rig.md): a run's surveys out, plans and offset wells in.

Written with the standard library's ElementTree in the element order of the Energistics
WITSML 2.1 schema (``Trajectory.xsd``, common v2.3), which the tests validate every written file
against (the XSDs are vendored under ``tests/data/witsml21/``) and read back with the
Energistics data types for Python (``energyml-witsml2-1``), a library that did not write it.

Elements a schema type inherits from the common (eml) schema are in its namespace, the rest in
WITSML's (``elementFormDefault="qualified"``). Units: MD in m, angles in ``dega``, gravity in
``gn`` (g), magnetic flux density in ``nT``, dogleg severity in ``dega/30m``.

Per station: ``Md``, ``TypeSurveyTool`` magnetic MWD, ``Incl``, ``Azi`` (true north; the
declination used is ``MagDeclUsed`` of the trajectory and ``StnMagDeclUsed`` of each station),
``Mtf``/``Gtf``, the field references, ``MSACorUsed`` where drift tracking (a multi-station
estimate of the sensors' errors) corrected it, ``StatusTrajStation`` (``position`` where QC
passed, else ``rejected``), ``RawData`` (the calibrated axial and transverse components before
drift correction), ``CorUsed`` (what drift tracking changed in each component, and the
declination and sensor offset) and ``Valid`` (the survey's gravity and magnetic field totals
and dip: the QC values).
"""

from __future__ import annotations

import math
import uuid
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from estimators.errors import InputError
from pipeline.files.outputs import replacing

WITSML_NS = "http://www.energistics.org/energyml/data/witsmlv2"
EML_NS = "http://www.energistics.org/energyml/data/commonv2"
SCHEMA_VERSION = "2.1"
ET.register_namespace("", WITSML_NS)
ET.register_namespace("eml", EML_NS)

# angle and length units the reader converts from (to deg and m)
_ANGLE_TO_DEG = {"dega": 1.0, "rad": math.degrees(1.0), "0.001 seca": 1.0 / 3.6e6}
_LENGTH_TO_M = {"m": 1.0, "ft": 0.3048, "ft[US]": 1200.0 / 3937.0, "km": 1000.0}


@dataclass(frozen=True)
class StationOut:
    """One survey as the WITSML file holds it. Vectors are tool-frame (x, y transverse; z
    axial): ``g_raw`` in g and ``h_raw_nt`` before drift correction, ``g_cor``/``h_cor_nt`` the
    correction drift tracking applied (zero where it did not run)."""

    station: int
    time_utc: datetime
    md_m: float
    inc_deg: float
    azi_true_deg: float
    mtf_deg: float
    gtf_deg: float
    g_raw: Sequence[float]
    h_raw_nt: Sequence[float]
    g_cor: Sequence[float]
    h_cor_nt: Sequence[float]
    gl_g: float
    hl_nt: float
    dip_deg: float
    qc_pass: bool
    tracked: bool


@dataclass(frozen=True)
class RunOut:
    """What the trajectory says of the whole run."""

    name: str
    declination_deg: float
    gravity_ref_g: float
    field_ref_nt: float | None
    dip_ref_deg: float | None
    sensor_offset_m: float = 0.0
    created_utc: datetime | None = None


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _w(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    el = ET.SubElement(parent, _q(WITSML_NS, tag), attrib)
    if text is not None:
        el.text = text
    return el


def _e(parent: ET.Element, tag: str, text: str | None = None, **attrib: str) -> ET.Element:
    el = ET.SubElement(parent, _q(EML_NS, tag), attrib)
    if text is not None:
        el.text = text
    return el


def _num(x: float) -> str:
    return repr(float(x))


def _stamp(t: datetime) -> str:
    return t.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _measure(parent: ET.Element, tag: str, value: float, uom: str) -> None:
    """A measure element, left out where the value is undefined (a NaN azimuth)."""
    if math.isfinite(value):
        _w(parent, tag, _num(value), uom=uom)


def _md(parent: ET.Element, tag: str, md_m: float, ns: str) -> None:
    el = ET.SubElement(parent, _q(ns, tag))
    _e(el, "MeasuredDepth", _num(md_m), uom="m")


def _wellbore_ref(parent: ET.Element, name: str) -> None:
    ref = _w(parent, "Wellbore")
    _e(ref, "Uuid", str(uuid.uuid5(uuid.NAMESPACE_URL, f"mwd-pipeline/wellbore/{name}")))
    _e(ref, "QualifiedType", "witsml21.Wellbore")
    _e(ref, "Title", name)


def _station(parent: ET.Element, s: StationOut, run: RunOut, stamp: str) -> None:
    st = _w(parent, "TrajectoryStation", uid=f"stn-{s.station}")
    _e(st, "Creation", stamp)
    _e(st, "LastUpdate", stamp)
    _md(st, "Md", s.md_m, EML_NS)
    _w(st, "DTimStn", _stamp(s.time_utc))
    _w(st, "TypeTrajStation", "MD INCL and AZI")
    _w(st, "TypeSurveyTool", "magnetic MWD")
    _w(st, "CalcAlgorithm", "minimum curvature")
    _measure(st, "Incl", s.inc_deg, "dega")
    _measure(st, "Azi", s.azi_true_deg, "dega")
    _measure(st, "Mtf", s.mtf_deg, "dega")
    _measure(st, "Gtf", s.gtf_deg, "dega")
    _w(st, "MSACorUsed", "true" if s.tracked else "false")
    _measure(st, "GravTotalFieldReference", run.gravity_ref_g, "gn")
    if run.field_ref_nt is not None:
        _measure(st, "MagTotalFieldReference", run.field_ref_nt, "nT")
    if run.dip_ref_deg is not None:
        _measure(st, "MagDipAngleReference", run.dip_ref_deg, "dega")
    _w(st, "StatusTrajStation", "position" if s.qc_pass else "rejected")
    raw = _w(st, "RawData")
    for tag, v in zip(
        ("GravAxialRaw", "GravTran1Raw", "GravTran2Raw"), _axial_first(s.g_raw), strict=True
    ):
        _measure(raw, tag, v, "gn")
    for tag, v in zip(
        ("MagAxialRaw", "MagTran1Raw", "MagTran2Raw"), _axial_first(s.h_raw_nt), strict=True
    ):
        _measure(raw, tag, v, "nT")
    cor = _w(st, "CorUsed")
    gtags = ("GravAxialAccelCor", "GravTran1AccelCor", "GravTran2AccelCor")
    for tag, v in zip(gtags, _axial_first(s.g_cor), strict=True):
        _measure(cor, tag, v, "gn")
    axial, tran1, tran2 = _axial_first(s.h_cor_nt)
    for tag, v in (("MagTran1MSACor", tran1), ("MagTran2MSACor", tran2), ("MagAxialMSACor", axial)):
        _measure(cor, tag, v, "nT")
    _measure(cor, "StnMagDeclUsed", run.declination_deg, "dega")
    _measure(cor, "DirSensorOffset", run.sensor_offset_m, "m")
    valid = _w(st, "Valid")
    _measure(valid, "MagTotalFieldCalc", s.hl_nt, "nT")
    _measure(valid, "MagDipAngleCalc", s.dip_deg, "dega")
    _measure(valid, "GravTotalFieldCalc", s.gl_g, "gn")


def _axial_first(v: Sequence[float]) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)
    return z, x, y


def trajectory_xml(stations: Iterable[StationOut], run: RunOut) -> ET.ElementTree:
    """The run as one WITSML 2.1 ``Trajectory`` element tree (stations in MD order)."""
    rows = sorted(stations, key=lambda s: s.md_m)
    created = run.created_utc or datetime.now(UTC)
    stamp = _stamp(created)
    root = ET.Element(
        _q(WITSML_NS, "Trajectory"),
        {"uuid": str(uuid.uuid4()), "schemaVersion": SCHEMA_VERSION},
    )
    cit = _e(root, "Citation")
    _e(cit, "Title", f"MWD surveys {run.name}")
    _e(cit, "Originator", "mwd-pipeline")
    _e(cit, "Creation", stamp)
    _e(cit, "Format", "mwd-pipeline WITSML 2.1 trajectory")
    _e(root, "ActiveStatus", "inactive")
    index = _e(root, "Index")
    _e(index, "IndexKind", "measured depth")
    _e(index, "Uom", "m")
    _e(index, "Direction", "increasing")
    if rows:
        interval = _e(root, "MdInterval")
        _e(interval, "MdMin", _num(rows[0].md_m))
        _e(interval, "MdMax", _num(rows[-1].md_m))
        _e(interval, "Uom", "m")
        _w(root, "DTimTrajEnd", _stamp(max(s.time_utc for s in rows)))
        _w(root, "DTimTrajStart", _stamp(min(s.time_utc for s in rows)))
    _w(root, "Definitive", "false")
    _w(root, "Memory", "false")
    for s in rows:
        _station(root, s, run, stamp)
    _wellbore_ref(root, run.name)
    _w(root, "MagDeclUsed", _num(run.declination_deg), uom="dega")
    if rows:
        _md(root, "MdMaxMeasured", rows[-1].md_m, WITSML_NS)
        _md(root, "MdTieOn", rows[0].md_m, WITSML_NS)
    _w(root, "NominalCalcAlgorithm", "minimum curvature")
    _w(root, "NominalTypeSurveyTool", "magnetic MWD")
    _w(root, "NominalTypeTrajStation", "MD INCL and AZI")
    _w(root, "AziRef", "true north")
    tree = ET.ElementTree(root)
    ET.indent(tree)
    return tree


def write_trajectory(path: str | Path, stations: Iterable[StationOut], run: RunOut) -> None:
    """The trajectory written to ``path`` whole or not at all (a temporary, then a rename)."""
    tree = trajectory_xml(stations, run)
    with replacing(path, binary=True) as f:
        tree.write(f, encoding="utf-8", xml_declaration=True)


@dataclass(frozen=True)
class TrajectoryIn:
    """Stations read from a WITSML 2.1 Trajectory: MD (m), inclination and azimuth (deg), the
    azimuth's north reference as the file says it (``AziRef``, "true north" if absent)."""

    md_m: np.ndarray
    inc_deg: np.ndarray
    azi_deg: np.ndarray
    azi_ref: str


def read_trajectory(path: str | Path) -> TrajectoryIn:
    """A WITSML 2.1 Trajectory's stations; :class:`InputError` naming the file and the station
    (its ``uid``, or its position) for anything that is not one."""
    where = str(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"not XML: {exc}", where=where) from None
    except OSError as exc:
        raise InputError(exc.strerror or str(exc), where=where) from None
    if root.tag != _q(WITSML_NS, "Trajectory"):
        raise InputError(f"not a WITSML 2.1 Trajectory (root element {root.tag})", where=where)
    ref = root.findtext(_q(WITSML_NS, "AziRef")) or "true north"
    md, inc, azi = [], [], []
    for k, st in enumerate(root.iter(_q(WITSML_NS, "TrajectoryStation")), start=1):
        at = f"{where}: station {st.get('uid') or k}"
        depth = st.find(f"{_q(EML_NS, 'Md')}/{_q(EML_NS, 'MeasuredDepth')}")
        md.append(_value(depth, _LENGTH_TO_M, at, "Md"))
        inc.append(_value(st.find(_q(WITSML_NS, "Incl")), _ANGLE_TO_DEG, at, "Incl"))
        azi.append(_value(st.find(_q(WITSML_NS, "Azi")), _ANGLE_TO_DEG, at, "Azi"))
    if not md:
        raise InputError("a Trajectory with no TrajectoryStation", where=where)
    return TrajectoryIn(np.array(md), np.array(inc), np.array(azi), ref)


def _value(el: ET.Element | None, units: dict[str, float], at: str, name: str) -> float:
    if el is None or el.text is None:
        raise InputError(f"no {name}", where=at)
    uom = el.get("uom", "")
    if uom not in units:
        raise InputError(f"{name} in {uom!r}: not one of {', '.join(units)}", where=at)
    try:
        v = float(el.text)
    except ValueError:
        raise InputError(f"{name} {el.text!r} is not a number", where=at) from None
    if not math.isfinite(v):
        raise InputError(f"{name} {el.text!r} is not a number", where=at)
    return v * units[uom]
