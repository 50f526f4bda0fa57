"""``coordar`` command line: one subcommand per module in :mod:`coordar_cli.commands`.

Each command module defines ``add_arguments(parser)`` and ``run(args) -> int``; modules are
imported only when their command runs, so ``coordar --help`` stays fast. A
:class:`coordar.errors.CoordARError` that reaches :func:`main` (a bad file, argument or
checkpoint) is printed as one line naming the command, exit status 2; any other exception is a
bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

DESCRIPTION = ("CoordAR: the 6D pose of a novel object in an RGB-D query view, from one or a "
               "few posed RGB-D reference views.")

#: subcommand -> (module under coordar_cli.commands, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "generate": ("generate", "render reference/query pair datasets with sim_scenes"),
    "export-bop": ("export_bop", "render tabletop scenes as a BOP-format dataset"),
    "contact-sheet": ("contact_sheet", "write a PNG contact sheet of sample pairs"),
    "train": ("train", "train the ROC tokenizer or the estimator"),
    "estimate": ("estimate", "estimate a query pose from .npz views"),
    "bench": ("bench", "benchmark CoordAR against the classical baseline"),
    "demo": ("demo", "end-to-end demo: references, estimation, pick-and-place"),
    "track": ("track", "first-frame pose tracking on a simulated camera sequence"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="coordar", description=DESCRIPTION,
        epilog="`coordar demo` runs the whole pipeline end to end; `coordar COMMAND --help` "
               "gives each command's options.")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        try:
            importlib.import_module(f"coordar_cli.commands.{module}").add_arguments(p)
        except ModuleNotFoundError as exc:  # a command not yet available in this build
            if exc.name != f"coordar_cli.commands.{module}":
                raise
            p.set_defaults(_missing=True)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "_missing", False):
        parser.error(f"command {args.command!r} is not available in this build")
    module = importlib.import_module(f"coordar_cli.commands.{args._module}")
    from coordar.errors import CoordARError

    try:
        return int(module.run(args) or 0)
    except CoordARError as exc:
        print(f"coordar {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
