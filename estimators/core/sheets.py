"""Data-sheet figures of the sensors: calibration priors, tolerances, simulator ranges.

The accelerometer figures are the JA5M36's (the paper's Table 1). The magnetometer sheet is a
generic MWD fluxgate triad of the same class; its numbers are the project's assumption, chosen
to match the tools the paper describes (8e-5 V/nT puts the Earth's field at a few volts).

Operating temperature: Table 1 gives none, and the maker's sheet it cites (JAE, "MWD Servo
Accelerometers", the paper's reference [19]) is not in the repository. The range below is the
project's assumption for both triads: -40 to +175 degC, the rating of MWD directional modules of
this class (downhole tools are rated 150 or 175 degC; the paper's wells reach about 130 degC, its
calibration runs 25 to 80 degC). A reading outside it is not a sensor's: a corrupt row, or a
temperature in the wrong unit.
"""

from __future__ import annotations

from dataclasses import dataclass

from estimators.core.sensor_model import TriadKind


@dataclass(frozen=True)
class SensorSheet:
    """Tolerances of one sensor type (every figure is a maximum magnitude unless named nominal).

    Attributes
    ----------
    sf_nominal : V/g or V/nT
    sf_tolerance : relative, e.g. 0.05 for +-5 %
    bias_max : g or nT
    alignment_max_rad : non-orthogonality terms
    sf_tempco_max : relative per degC (180 ppm/degC is 180e-6)
    bias_tempco_max : g or nT per degC
    noise : white noise of one averaged static reading, g or nT (1 sigma)
    range : full scale, g or nT
    operating_temp_c : (low, high) temperatures the sensor is rated to work at, degC
    sf_plausible : (low, high) range of SF values accepted in a calibration file at all
    bias_walk_per_sqrt_h : in-run bias drift as a random walk, g/sqrt(h) or nT/sqrt(h) (1 sigma)
    sf_walk_per_sqrt_h : in-run relative SF drift as a random walk, 1/sqrt(h) (1 sigma)

    The two drift figures are not on the manufacturers' sheets; they are the project's assumption
    for these sensors downhole (temperature history, ageing), chosen so that a five-hour run
    drifts by a few mG, a few hundred nT and a few hundred ppm (1 sigma), the drift the
    simulator's default run has. They set the drift tracker's process noise.
    """

    name: str
    kind: TriadKind
    unit: str
    sf_nominal: float
    sf_tolerance: float
    bias_max: float
    alignment_max_rad: float
    sf_tempco_max: float
    bias_tempco_max: float
    noise: float
    range: float
    operating_temp_c: tuple[float, float]
    sf_plausible: tuple[float, float]
    bias_walk_per_sqrt_h: float = 0.0
    sf_walk_per_sqrt_h: float = 0.0


OPERATING_TEMP_C = (-40.0, 175.0)  # the project's assumption: see the module docstring

JA5M36 = SensorSheet(
    name="JA5M36",
    kind="accel",
    unit="g",
    sf_nominal=3.0,
    sf_tolerance=0.05,
    bias_max=10e-3,
    alignment_max_rad=2e-3,
    sf_tempco_max=180e-6,
    bias_tempco_max=100e-6,
    noise=20e-6,
    range=4.0,
    operating_temp_c=OPERATING_TEMP_C,
    sf_plausible=(0.5, 20.0),
    bias_walk_per_sqrt_h=1.0e-3,
    sf_walk_per_sqrt_h=150e-6,
)

FLUXGATE = SensorSheet(
    name="MWD fluxgate",
    kind="mag",
    unit="nT",
    sf_nominal=8.0e-5,
    sf_tolerance=0.05,
    bias_max=300.0,
    alignment_max_rad=2e-3,
    sf_tempco_max=100e-6,
    bias_tempco_max=2.0,
    noise=3.0,
    range=65000.0,
    operating_temp_c=OPERATING_TEMP_C,
    sf_plausible=(8.0e-6, 8.0e-4),
    bias_walk_per_sqrt_h=100.0,
    sf_walk_per_sqrt_h=150e-6,
)

SHEETS: dict[TriadKind, SensorSheet] = {"accel": JA5M36, "mag": FLUXGATE}

# The tool's severe-shock level, g: a shock over it is what the tool counts in its mud-pulse
# SURVEY status (bit 0, "shock over 100 g") and SHOCK frames (mudpulse.md). Jar impacts reach
# hundreds to thousands of g and may damage a sensor; drilling vibration stays at a few g. Over
# it the doctor calls an impact a jar, the drift tracker stops learning, the live view raises
# a shock event.
SEVERE_SHOCK_G = 100.0
