"""What a simulated run looks like: every knob, with defaults that make a realistic 5-hour run."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, get_args

import numpy as np

from estimators.core.sensor_model import ALL_SENSORS, FloatArray
from estimators.errors import InputError
from pipeline.sim.interference import BhaSpec, check_bhas

FaultKind = Literal["bias_jump", "scale_change", "stuck", "dead", "noisy", "misalignment"]
FAULT_KINDS: tuple[str, ...] = get_args(FaultKind)


@dataclass(frozen=True)
class ImpactSpec:
    """A jar impact in the drilling stretch that follows station ``after_station``."""

    after_station: int
    peak_g: float = 1000.0
    fraction: float = 0.5  # where in that stretch, 0..1
    duration_s: float = 0.03  # decay time of the burst envelope x 3


@dataclass(frozen=True)
class FaultSpec:
    """Damage to one sensor from an impact onward.

    ``size``: bias_jump in g (accelerometers) or nT (magnetometers); scale_change relative
    (0.01 is +1 %); noisy as a multiple of the sensor's noise; misalignment in deg, the sensor
    tilted towards the next one of its triad (:func:`pipeline.sim.forward_model.tilted`);
    unused for stuck and dead.
    """

    sensor: str
    kind: FaultKind
    size: float = 0.0
    impact: int = 0

    def __post_init__(self) -> None:
        if self.sensor not in ALL_SENSORS:
            raise InputError(f"fault sensor {self.sensor!r} is not one of {', '.join(ALL_SENSORS)}")
        if self.kind not in FAULT_KINDS:
            raise InputError(f"fault kind {self.kind!r} is not one of {', '.join(FAULT_KINDS)}")


@dataclass(frozen=True)
class InterferenceSpec:
    """An extra field (nT, north/east/down) at some stations, e.g. from nearby casing."""

    stations: tuple[int, ...]
    field_ned_nt: tuple[float, float, float]


@dataclass(frozen=True)
class Scenario:
    """A seeded downhole run. Times in s, depths in m, angles in deg, noise 1 sigma per sample."""

    seed: int = 1
    serial: int = 4242
    # well
    n_stations: int = 48
    md_start_m: float = 500.0
    stand_m: float = 30.0
    sensor_offset_m: float = 15.0  # bit to directional sensors: the rig's bit depth is this deeper
    inc_start_deg: float = 2.0
    inc_end_deg: float = 60.0
    azi_start_deg: float = 40.0
    azi_end_deg: float = 70.0
    # timing
    rate_hz: float = 10.0
    burst_rate_hz: float = 1000.0
    burst_window_s: float = 1.0
    station_s: float = 60.0
    drill_s: float = 300.0
    rpm: float = 100.0
    slide_fraction: float = 0.3
    # a second shot at another toolface, the same depth: at stations below this inclination
    # (deg; None: never) the tool is turned on bottom, pumps off, by about
    # ``second_shot_turn_deg`` over ``turn_s`` and surveyed again for ``station_s``
    second_shot_below_deg: float | None = None
    second_shot_turn_deg: float = 180.0
    turn_s: float = 30.0
    # dynamics and noise
    vib_lateral_g: float = 0.3
    vib_axial_g: float = 0.1
    noise_accel_g: float = 100e-6
    noise_mag_nt: float = 20.0
    noise_temp_c: float = 0.02
    # thermal
    surface_temp_c: float = 25.0
    gradient_c_per_m: float = 0.03
    circulation_cooling_c: float = 5.0
    thermal_tau_s: float = 1200.0
    # drift: 1-sigma random-walk deviation reached at the end of the run
    drift_accel_bias_g: float = 2e-3
    drift_accel_sf: float = 300e-6
    drift_mag_bias_nt: float = 200.0
    drift_mag_sf: float = 300e-6
    drift_knot_s: float = 600.0  # spacing of the random-walk knots the spline joins
    # references
    site_lat_deg: float = 31.32
    site_lon_deg: float = 48.68
    site_alt_m: float = 0.0
    date: str = "2026-12-01"
    gravity_g: float = 1.0
    field_nt: float | None = None  # explicit values override the IGRF ones
    dip_deg: float | None = None
    declination_deg: float | None = None
    # station-to-station variation of the true gravity, total field and dip about the
    # reference (diurnal, along-hole gradients), 1 sigma, white over stations
    ref_noise_gravity_g: float = 0.0
    ref_noise_field_nt: float = 0.0
    ref_noise_dip_deg: float = 0.0
    # events
    impacts: tuple[ImpactSpec, ...] = ()
    fault: FaultSpec | None = None
    interference: tuple[InterferenceSpec, ...] = ()
    # drillstring interference, one entry per BHA run (pipeline/sim/interference.py)
    bha: tuple[BhaSpec, ...] = ()
    # the tool: coefficients drawn from the sheets, or nominal ones
    nominal_tool: bool = False
    tags: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.n_stations < 2:
            raise InputError("a run needs at least 2 stations")
        for imp in self.impacts:
            if not 0 <= imp.after_station < self.n_stations - 1:
                raise InputError(
                    f"impact after station {imp.after_station}: there are only "
                    f"{self.n_stations - 1} drilling stretches"
                )
        if self.fault is not None and not 0 <= self.fault.impact < len(self.impacts):
            raise InputError("a fault needs the impact that causes it (add --impact-after)")
        if self.second_shot_below_deg is not None and not self.turn_s > 0:
            raise InputError(f"a turn between shots of {self.turn_s} s: must be positive")
        bha_problem = check_bhas(self.bha, self.n_stations)
        if bha_problem is not None:
            raise InputError(bha_problem)

    @property
    def station_inc_deg(self) -> FloatArray:
        """The planned inclination of each station, deg: a steady build from start to end."""
        frac = np.arange(self.n_stations) / (self.n_stations - 1)
        return np.asarray(self.inc_start_deg + (self.inc_end_deg - self.inc_start_deg) * frac)

    @property
    def second_shots(self) -> tuple[int, ...]:
        """The stations surveyed twice (``second_shot_below_deg``)."""
        if self.second_shot_below_deg is None:
            return ()
        below = self.station_inc_deg < self.second_shot_below_deg
        return tuple(int(k) for k in np.flatnonzero(below))

    @property
    def duration_s(self) -> float:
        """From the first station's start to the last one's end, s."""
        shots = self.n_stations + len(self.second_shots)
        turns = len(self.second_shots) * self.turn_s
        return shots * self.station_s + turns + (self.n_stations - 1) * self.drill_s

    def at_default_drift_rate(self) -> Scenario:
        """The same run drifting at the default run's rate, the sensor sheets' (``SHEETS``).

        The ``drift_*`` figures are the deviations reached at the end of a run, whatever its
        length, so a short run drifts faster than any tool should (four stations: 3.9 times the
        sheets' rate). A random walk's deviation grows with the square root of time: scaled by
        ``sqrt(duration / default duration)``, the run drifts as the default five-hour run does.
        """
        k = math.sqrt(self.duration_s / Scenario().duration_s)
        return dataclasses.replace(
            self,
            drift_accel_bias_g=self.drift_accel_bias_g * k,
            drift_accel_sf=self.drift_accel_sf * k,
            drift_mag_bias_nt=self.drift_mag_bias_nt * k,
            drift_mag_sf=self.drift_mag_sf * k,
        )

    def without_drift(self) -> Scenario:
        return dataclasses.replace(
            self,
            drift_accel_bias_g=0.0,
            drift_accel_sf=0.0,
            drift_mag_bias_nt=0.0,
            drift_mag_sf=0.0,
        )

    def to_mapping(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        if not self.bha:  # a run without drillstring interference writes what it always did
            del out["bha"]
        if self.second_shot_below_deg is None:  # and one without second shots too
            for name in ("second_shot_below_deg", "second_shot_turn_deg", "turn_s"):
                del out[name]
        return out

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> Scenario:
        d = dict(data)
        d["impacts"] = tuple(ImpactSpec(**i) for i in d.get("impacts", ()))
        d["fault"] = FaultSpec(**d["fault"]) if d.get("fault") else None
        d["interference"] = tuple(
            InterferenceSpec(tuple(i["stations"]), tuple(i["field_ned_nt"]))
            for i in d.get("interference", ())
        )
        d["bha"] = tuple(BhaSpec.from_mapping(b) for b in d.get("bha", ()))
        return cls(**d)
