"""The simulator's forward model, written apart from the estimators, agrees with them.

``pipeline.sim.forward_model`` (scipy's Rotation, the paper's eqs 1-8 written out) and the
estimators' own forward model (``estimators.core.attitude``, ``TriadCoefficients.to_volts``) give
the same volts over random attitudes, fields, temperatures and coefficient sets; the volts the
simulator makes survey back, through the estimators' inverse, to the attitude it was given; and
the simulated firmware's inverse (``pipeline.sim.firmware``) undoes the estimators' forward model.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass

import numpy as np
import pytest

from estimators.core.attitude import earth_field_ned, tool_vectors
from estimators.core.calibration import Calibration
from estimators.core.sensor_model import FloatArray, TriadCoefficients, TriadKind
from estimators.core.survey import compute_surveys, wrap_deg
from pipeline.sim.firmware import (
    gravity_toolface_deg,
    inclination_deg,
    magnetic_toolface_deg,
    triad_vectors,
)
from pipeline.sim.forward_model import (
    earth_field_ned_nt,
    earth_vectors_in_tool,
    tool_to_ned,
    triad_volts,
)
from tests.conftest import ROOT

VOLTS_REL_TOL = 1e-12  # the bound: |dV| / |V| of a sample, the two forward models
VECTOR_REL_TOL = 1e-12  # G or H back from volts, relative to |G| or |H|
ANGLE_TOL_DEG = 1e-9  # the survey round trip of conventions.md, away from vertical
CLOSED_FORM_TOL = 1e-15  # Rotation against conventions.md's closed form of G, g
N_SETS = 25
N_ATTITUDES = 400

# coefficient draws far wider than any data sheet, so that no term hides behind a small one
SF_RANGE: dict[TriadKind, tuple[float, float]] = {"accel": (0.5, 6.0), "mag": (2e-5, 2e-4)}
BIAS_MAX: dict[TriadKind, float] = {"accel": 0.05, "mag": 2000.0}
M_MAX = 0.02


@dataclass(frozen=True)
class Case:
    """One random tool in random surroundings: attitudes, field, temperatures."""

    accel: TriadCoefficients
    mag: TriadCoefficients
    T_C: float
    inc_rad: FloatArray
    azi_rad: FloatArray
    tf_rad: FloatArray
    gravity_g: float
    field_nt: float
    dip_deg: float
    temp_c: FloatArray

    @property
    def calibration(self) -> Calibration:
        return Calibration(self.accel, self.mag, self.T_C)


def _triad(kind: TriadKind, rng: np.random.Generator) -> TriadCoefficients:
    sf0 = rng.uniform(*SF_RANGE[kind], 3)
    sf = np.column_stack([sf0, sf0[:, None] * rng.uniform(-1, 1, (3, 3)) * [1e-3, 1e-5, 1e-7]])
    b0 = BIAS_MAX[kind]
    bias = np.column_stack([rng.uniform(-b0, b0, (3, 1)), rng.uniform(-1, 1, (3, 3)) * b0 * 1e-2])
    m = rng.uniform(-M_MAX, M_MAX, (3, 3))
    np.fill_diagonal(m, 0.0)
    return TriadCoefficients(kind, sf, bias, m)


def _case(seed: int, min_inc_deg: float = 0.0) -> Case:
    rng = np.random.default_rng([seed, 0xF0D])
    n = N_ATTITUDES
    lo = np.cos(np.radians(min_inc_deg))
    return Case(
        accel=_triad("accel", rng),
        mag=_triad("mag", rng),
        T_C=float(rng.uniform(20.0, 40.0)),
        inc_rad=np.arccos(rng.uniform(-lo, lo, n)),  # uniform over the sphere
        azi_rad=rng.uniform(0.0, 2 * np.pi, n),
        tf_rad=rng.uniform(0.0, 2 * np.pi, n),
        gravity_g=float(rng.uniform(0.97, 1.03)),
        field_nt=float(rng.uniform(20000.0, 65000.0)),
        dip_deg=float(rng.uniform(-80.0, 80.0)),
        temp_c=rng.uniform(-20.0, 175.0, n),
    )


def _sim_volts(c: Case) -> tuple[FloatArray, FloatArray]:
    attitude = tool_to_ned(c.inc_rad, c.azi_rad, c.tf_rad)
    G, H = earth_vectors_in_tool(attitude, c.gravity_g, earth_field_ned_nt(c.field_nt, c.dip_deg))
    return triad_volts(c.accel, G, c.temp_c, c.T_C), triad_volts(c.mag, H, c.temp_c, c.T_C)


def _estimators_vectors(c: Case) -> tuple[FloatArray, FloatArray]:
    return tool_vectors(
        c.inc_rad, c.azi_rad, c.tf_rad, c.gravity_g, earth_field_ned(c.field_nt, c.dip_deg)
    )


def _row_relative(a: FloatArray, b: FloatArray) -> float:
    """The largest ``|a - b|`` of a row against the size of that row of ``b``."""
    return float(np.max(np.max(np.abs(a - b), axis=1) / np.linalg.norm(b, axis=1)))


def test_attitude_is_the_conventions_rotation() -> None:
    """G is conventions.md's ``g [-sin I cos t, sin I sin t, cos I]``; a vertical tool sees the
    horizontal field at ``azi + tf`` from its A axis; a hand case: horizontal, heading east,
    high side up, the C axis points east and the A axis up."""
    c = _case(0)
    G, _ = earth_vectors_in_tool(tool_to_ned(c.inc_rad, c.azi_rad, c.tf_rad), 1.0, [0, 0, 0])
    i, t = c.inc_rad, c.tf_rad
    closed = np.column_stack([-np.sin(i) * np.cos(t), np.sin(i) * np.sin(t), np.cos(i)])
    np.testing.assert_allclose(G, closed, rtol=0, atol=CLOSED_FORM_TOL * 4)

    f_ned = earth_field_ned_nt(50000.0, 60.0)
    _, H = earth_vectors_in_tool(tool_to_ned(0.0, c.azi_rad, c.tf_rad), 1.0, f_ned)
    a = c.azi_rad + c.tf_rad
    expected = np.column_stack(
        [f_ned[0] * np.cos(a), -f_ned[0] * np.sin(a), np.full_like(a, f_ned[2])]
    )
    np.testing.assert_allclose(H, expected, rtol=0, atol=50000.0 * CLOSED_FORM_TOL * 4)

    G1, H1 = earth_vectors_in_tool(tool_to_ned(np.pi / 2, np.pi / 2, 0.0), 1.0, [0.0, 1.0, 0.0])
    np.testing.assert_allclose(G1, [[-1.0, 0.0, 0.0]], atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(H1, [[0.0, 0.0, 1.0]], atol=CLOSED_FORM_TOL)


@pytest.mark.parametrize("seed", range(N_SETS))
def test_the_two_forward_models_give_the_same_volts(seed: int) -> None:
    c = _case(seed)
    va_sim, vm_sim = _sim_volts(c)
    G, H = _estimators_vectors(c)
    va = c.accel.to_volts(G, c.temp_c, c.T_C)
    vm = c.mag.to_volts(H, c.temp_c, c.T_C)
    assert _row_relative(va_sim, va) <= VOLTS_REL_TOL
    assert _row_relative(vm_sim, vm) <= VOLTS_REL_TOL


@pytest.mark.parametrize("seed", range(N_SETS))
def test_simulated_volts_survey_back_to_the_attitude(seed: int) -> None:
    """Sim forward, estimators inverse: the attitude, G_L, H_L and dip that went in."""
    c = _case(seed, min_inc_deg=1.0)
    va, vm = _sim_volts(c)
    cal = c.calibration
    sv = compute_surveys(cal.gravity(va, c.temp_c), cal.field(vm, c.temp_c))
    np.testing.assert_allclose(sv.inc_deg, np.degrees(c.inc_rad), rtol=0, atol=ANGLE_TOL_DEG)
    for got, want in ((sv.azi_deg, c.azi_rad), (sv.gtf_deg, c.tf_rad)):
        assert np.max(np.abs(wrap_deg(got - np.degrees(want)))) <= ANGLE_TOL_DEG
    np.testing.assert_allclose(sv.gl_g, c.gravity_g, rtol=VECTOR_REL_TOL)
    np.testing.assert_allclose(sv.hl_nt, c.field_nt, rtol=VECTOR_REL_TOL)
    np.testing.assert_allclose(sv.dip_deg, c.dip_deg, rtol=0, atol=ANGLE_TOL_DEG)


@pytest.mark.parametrize("seed", range(N_SETS))
def test_the_firmware_undoes_the_estimators_forward_model(seed: int) -> None:
    """Estimators forward, the simulated tool's inverse: the same vectors and angles."""
    c = _case(seed, min_inc_deg=1.0)
    G, H = _estimators_vectors(c)
    va = c.accel.to_volts(G, c.temp_c, c.T_C)
    vm = c.mag.to_volts(H, c.temp_c, c.T_C)
    G_fw = triad_vectors(c.accel, va, c.temp_c, c.T_C)
    H_fw = triad_vectors(c.mag, vm, c.temp_c, c.T_C)
    assert _row_relative(G_fw, G) <= VECTOR_REL_TOL
    assert _row_relative(H_fw, H) <= VECTOR_REL_TOL
    np.testing.assert_allclose(inclination_deg(G_fw), np.degrees(c.inc_rad), atol=ANGLE_TOL_DEG)
    assert np.max(np.abs(wrap_deg(gravity_toolface_deg(G_fw) - np.degrees(c.tf_rad)))) <= (
        ANGLE_TOL_DEG
    )
    # magnetic toolface of a vertical tool is azimuth + gravity toolface
    _, H0 = tool_vectors(0.0, c.azi_rad, c.tf_rad, 1.0, earth_field_ned(c.field_nt, c.dip_deg))
    H0_fw = triad_vectors(c.mag, c.mag.to_volts(H0, c.temp_c, c.T_C), c.temp_c, c.T_C)
    mtf = np.degrees(c.azi_rad + c.tf_rad)
    assert np.max(np.abs(wrap_deg(magnetic_toolface_deg(H0_fw) - mtf))) <= ANGLE_TOL_DEG


# what pipeline/sim may take from the estimators: value types, constants and names, never a
# function that computes a reading (minimum curvature gives the truth path's depth, which sets
# the formation temperature, not a reading)
SIM_MAY_IMPORT = {
    "ALL_SENSORS",
    "Calibration",
    "FLOW",
    "FloatArray",
    "InputError",
    "OVERFLOW_BITS",
    "POWER_GOOD",
    "Reference",
    "SEVERE_SHOCK_G",
    "SHEETS",
    "Samples",
    "SensorSheet",
    "StationReading",
    "DEFAULT_T_C",
    "TriadCoefficients",
    "TriadKind",
    "coefficient_names",
    "minimum_curvature",
}
# the estimators' methods that turn volts into vectors or vectors into volts
READING_METHODS = ("gravity", "field", "to_volts", "to_vector_frame", "sf_star", "bias_star")


def test_the_simulator_takes_no_reading_from_the_estimators() -> None:
    names, calls = set(), []
    for path in (ROOT / "pipeline" / "sim").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("estimators"):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.Attribute) and node.attr in READING_METHODS:
                calls.append(f"{path.name}:{node.lineno} .{node.attr}")
    assert names <= SIM_MAY_IMPORT, sorted(names - SIM_MAY_IMPORT)
    assert not calls
