"""`pipeline uncertainty`: position and covariance at every station of a well (cli.md)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pipeline.wells import add_well_args

COLUMNS = (
    "md_m",
    "n_m",
    "e_m",
    "tvd_m",
    "cov_nn",
    "cov_ee",
    "cov_vv",
    "cov_ne",
    "cov_nv",
    "cov_ev",
    "sigma_h_m",
    "sigma_l_m",
    "sigma_a_m",
)


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "uncertainty",
        help="position and covariance at every station (ISCWSA MWD Rev 4/5, or the tool's own)",
        description="Minimum-curvature position and its north-east-vertical covariance (1 sigma, "
        "m^2) at every station of a well, with the highside, lateral and along-hole sigmas. "
        "WELL.csv is a survey CSV of ours or any CSV with md_m, inc_deg, azi_deg (n_m, e_m, "
        "tvd_m on the first row: the tie-on).",
    )
    p.add_argument("well", metavar="WELL.csv", help="md_m, inc_deg, azi_deg rows (see above)")
    p.add_argument("-o", "--out", default="-", metavar="OUT.csv", help="default: stdout")
    add_well_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    from pipeline.cliargs import reference_from_args  # noqa: PLC0415
    from pipeline.files.bench_csv import write_rows  # noqa: PLC0415
    from pipeline.messages import info  # noqa: PLC0415
    from pipeline.wells import setting_from_args, well_from_file  # noqa: PLC0415

    ref = reference_from_args(args)
    _, well = well_from_file(args.well, setting_from_args(args, ref), ref.declination_deg)
    c = well.cov_nev
    rows = [
        dict(
            zip(
                COLUMNS,
                (
                    well.md_m[k],
                    *well.position_m[k],
                    c[k, 0, 0],
                    c[k, 1, 1],
                    c[k, 2, 2],
                    c[k, 0, 1],
                    c[k, 0, 2],
                    c[k, 1, 2],
                    *well.sigma_hla_m[k],
                ),
                strict=True,
            )
        )
        for k in range(len(well.md_m))
    ]
    if args.out == "-":
        write_rows(sys.stdout, COLUMNS, rows)
    else:
        with open(args.out, "w", encoding="utf-8", newline="") as f:
            write_rows(f, COLUMNS, rows)
    end = well.sigma_hla_m[-1]
    info(
        "uncertainty",
        f"{len(rows)} stations, {args.model}; at MD {well.md_m[-1]:.2f} m 1-sigma highside "
        f"{end[0]:.2f} m, lateral {end[1]:.2f} m, along hole {end[2]:.2f} m"
        + ("" if args.out == "-" else f"; written to {args.out}"),
    )
    return 0
