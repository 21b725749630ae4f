"""``camrot eval omni3d GT.json PRED.json``: AP3D and pose metrics in the paper's table layout."""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ._args import positive_int, writable_file


def _omni3d(args: argparse.Namespace) -> int:
    from ..metrics.omni3d_eval import evaluate_omni3d, format_table
    from ..metrics.pose import OMNI3D, OMNINOCS
    conv = {"omni3d": OMNI3D, "omninocs": OMNINOCS}[args.axes]
    res = evaluate_omni3d(args.gt, args.pred, max_dets=args.max_dets, convention=conv)
    print(format_table(res))
    if args.json:
        def clean(d: dict) -> dict:                      # NaN (no value) -> null, for strict JSON
            return {k: clean(v) if isinstance(v, dict) else (None if v != v else v) for k, v in d.items()}
        out = {"overall": clean(res["overall"]), "per_category": clean(res["per_category"])}
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, allow_nan=False)
    return 0


def register(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``eval`` (with sub-command ``omni3d``) to an argparse sub-parsers object."""
    p = subparsers.add_parser("eval", help="evaluate predictions (exact IoU3D, AP3D, pose errors)")
    sub = p.add_subparsers(dest="eval_target", required=True)
    o = sub.add_parser("omni3d", help="Omni3D-format GT JSON + predictions JSON list")
    o.add_argument("gt", help="Omni3D GT JSON (images, annotations[, categories])")
    o.add_argument("pred", help="predictions JSON: a list of dicts (image_id, category, score, 3D box)")
    o.add_argument("--max-dets", type=positive_int, default=100, help="detections per image and category (default 100)")
    o.add_argument("--axes", choices=("omni3d", "omninocs"), default="omni3d",
                   help="object axis convention for GRAV/HEAD (omni3d: y gravity, x heading; omninocs: z up)")
    o.add_argument("--json", type=writable_file, help="also write the numbers to this JSON file")
    o.set_defaults(func=_omni3d)
    return p


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (``python -m camrot.cli.eval_cmd omni3d GT PRED``)."""
    parser = argparse.ArgumentParser(prog="camrot")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["eval"] + list(sys.argv[1:] if argv is None else argv))
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
