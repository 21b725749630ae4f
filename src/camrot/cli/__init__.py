"""The ``camrot`` console script. Each subcommand lives in its own module exposing
``register(subparsers)``, which adds a parser whose ``func(args) -> int`` runs it."""
from __future__ import annotations

import argparse
import importlib
import logging
import sys

SUBCOMMANDS = ("demo", "check", "augment", "eval_cmd")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = argparse.ArgumentParser(prog="camrot", description="3DRot: geometry-consistent camera rotation "
                                "and mirroring about the optical centre.")
    p.add_argument("--version", action="version", version=f"camrot {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more detail (-vv for debug)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            mod = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as e:  # a subcommand not built yet
            if e.name != f"{__name__}.{name}":
                raise
            continue
        mod.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("camrot").setLevel(level)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
