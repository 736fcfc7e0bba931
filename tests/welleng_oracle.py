"""welleng, the oracle of the uncertainty and clearance tests: its survey header for a reference."""

from __future__ import annotations

from welleng.survey import SurveyHeader

from estimators.uncertainty import SurveyReference


def welleng_header(ref: SurveyReference) -> SurveyHeader:
    """welleng's header for ``ref`` (true-north azimuths in degrees; the site's latitude and
    longitude only name it, the field values are the reference's)."""
    return SurveyHeader(
        latitude=50.0,
        longitude=2.0,
        b_total=ref.field_nt,
        dip=ref.dip_deg,
        declination=ref.declination_deg,
        G=ref.gravity_ms2,
        azi_reference="true",
        deg=True,
    )
