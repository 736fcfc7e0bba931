"""`pipeline clearance`: the ISCWSA separation factor of a reference well against offset wells at
every reference station (cli.md)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from pipeline.wells import add_well_args

COLUMNS = ("offset", "md_m", "offset_md_m", "ctc_m", "sf")
SF_FORMAT = "{:.4f}"


def register(sub: Any) -> argparse.ArgumentParser:
    from estimators.uncertainty.clearance import (  # noqa: PLC0415
        K_ISCWSA,
        SIGMA_PA_M,
        SURFACE_MARGIN_M,
    )

    p: argparse.ArgumentParser = sub.add_parser(
        "clearance",
        help="separation factor against offset wells at every reference station (ISCWSA)",
        description="The ISCWSA separation factor SF = (ctc - radii - surface margin) / "
        "(k sqrt(sigma_S^2 + sigma_pa^2)) of the reference well against each offset well, at "
        "every reference station and the closest point of the offset. Exit 0 when every SF >= "
        "--min-sf, 1 when some SF is below it, 2 on bad input.",
    )
    p.add_argument("reference", metavar="REFERENCE.csv", help="the well being drilled")
    p.add_argument("offsets", nargs="+", metavar="OFFSET.csv", help="the wells to keep clear of")
    p.add_argument("-o", "--out", default="-", metavar="OUT.csv", help="default: stdout")
    p.add_argument("--k", type=float, default=K_ISCWSA, help="the ISCWSA scaling factor")
    p.add_argument(
        "--sm-m", type=float, default=SURFACE_MARGIN_M, metavar="M", help="surface margin, m"
    )
    p.add_argument(
        "--sigma-pa-m", type=float, default=SIGMA_PA_M, metavar="M", help="projection ahead, m"
    )
    p.add_argument(
        "--ref-radius-m", type=float, default=0.0, metavar="R", help="reference hole radius"
    )
    p.add_argument(
        "--offset-radius-m", type=float, default=0.0, metavar="R", help="offset hole radius"
    )
    p.add_argument(
        "--from-md-m",
        type=float,
        default=None,
        metavar="M",
        help="reference stations above this MD, m, are not judged",
    )
    p.add_argument(
        "--min-sf",
        type=float,
        default=1.0,
        metavar="S",
        help="exit 1 below this separation factor (no unit)",
    )
    add_well_args(p)
    return p


def run(args: argparse.Namespace) -> int:
    import numpy as np  # noqa: PLC0415

    from estimators.errors import InputError  # noqa: PLC0415
    from estimators.uncertainty import ClearanceRule, separation  # noqa: PLC0415
    from pipeline.cliargs import reference_from_args  # noqa: PLC0415
    from pipeline.files.bench_csv import write_rows  # noqa: PLC0415
    from pipeline.messages import info  # noqa: PLC0415
    from pipeline.wells import setting_from_args, well_from_file  # noqa: PLC0415

    ref = reference_from_args(args)
    setting = setting_from_args(args, ref)
    _, reference = well_from_file(args.reference, setting, ref.declination_deg)
    judged = np.ones(reference.md_m.size, dtype=bool)
    if args.from_md_m is not None:
        judged = reference.md_m >= args.from_md_m
        if not judged.any():
            raise InputError(
                f"no reference station at or below --from-md-m {args.from_md_m:g}",
                where=args.reference,
            )
    rule = ClearanceRule(
        args.k, args.sm_m, args.sigma_pa_m, args.ref_radius_m, args.offset_radius_m
    )
    start_tvd = float(reference.position_m[0, 2])
    rows: list[dict[str, object]] = []
    worst: list[tuple[float, str, float]] = []
    for path in args.offsets:
        wf, offset = well_from_file(path, setting, ref.declination_deg)
        if not (offset.position_m[:, 2] > start_tvd).any():
            deepest = int(np.argmax(offset.position_m[:, 2]))
            raise InputError(
                f"no station below the reference's start (TVD {start_tvd:.2f} m in "
                f"{args.reference}); the deepest is at TVD {offset.position_m[deepest, 2]:.2f} m",
                where=path,
                line=wf.lines[deepest],
            )
        sep = separation(
            reference.position_m[judged], reference.cov_nev[judged], offset.path(), rule
        )
        for md, omd, ctc, sf in zip(
            reference.md_m[judged], sep.offset_md_m, sep.ctc_m, sep.sf, strict=True
        ):
            rows.append(
                {
                    "offset": wf.name,
                    "md_m": md,
                    "offset_md_m": omd,
                    "ctc_m": ctc,
                    "sf": SF_FORMAT.format(sf),
                }
            )
        k = int(np.argmin(sep.sf))
        worst.append((float(sep.sf[k]), wf.name, float(reference.md_m[judged][k])))
    if args.out == "-":
        write_rows(sys.stdout, COLUMNS, rows)
    else:
        with open(args.out, "w", encoding="utf-8", newline="") as f:
            write_rows(f, COLUMNS, rows)
    low, name, md = min(worst)
    below = sum(sf < args.min_sf for sf, _, _ in worst)
    info(
        "clearance",
        f"{len(args.offsets)} offset well(s), {int(judged.sum())} reference stations; lowest SF "
        f"{low:.2f} against {name} at MD {md:.2f} m; {below} well(s) below --min-sf {args.min_sf:g}"
        + ("" if args.out == "-" else f"; written to {args.out}"),
    )
    return 1 if below else 0
