"""`pipeline reference`: the reference values the other commands would use, printed."""

from __future__ import annotations

import argparse
import json
from typing import Any

from pipeline.cliargs import add_reference_args, reference_from_args

BAD_INPUT = 2


def register(sub: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = sub.add_parser(
        "reference", help="print gravity, field, dip and declination for the given flags"
    )
    add_reference_args(p)
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    return p


def run(args: argparse.Namespace) -> int:
    ref = reference_from_args(args)
    if args.json:
        print(json.dumps(ref.to_mapping()))
        return 0
    field = "-" if ref.field_nt is None else f"{ref.field_nt:.0f} nT"
    dip = "-" if ref.dip_deg is None else f"{ref.dip_deg:.3f} deg"
    print(
        f"gravity {ref.gravity_g:.6f} g   field {field}   dip {dip}   "
        f"declination {ref.declination_deg:+.3f} deg   ({ref.source})"
    )
    return 0
