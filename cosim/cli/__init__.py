"""``upfc-cosim`` command line: a thin shell over the libraries.

Each subcommand lives in ``cosim/cli/<name>.py`` with ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported only when their command runs, so ``upfc-cosim plant`` never loads FMPy or Dask.
User mistakes (:class:`plant.errors.UserInputError`, :class:`cosim.master.errors.CosimError`) print one line on stderr
and exit 2; nothing already computed is deleted.
"""
from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = {
    "plant": "operating point, Heffron-Phillips constants, A/B/C/D and modes of the SMIB + UPFC plant",
    "build": "write one FMU per component and one SSP file per controller set",
    "validate": "validate every FMU and SSP file in a folder",
    "run": "co-simulate a scenario (or solve it monolithically) and write results, summary and plots",
    "design": "mu-synthesis (D-K iteration), reduction and mu-analysis of Kpe2 and Kvdc",
    "report": "run every scenario for every set and write one report",
    "sweep": "many co-simulations over the uncertainty region, on Dask",
}


def _parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only`` the options of that command alone are loaded (its module's imports cost up to
    2 s: python-control, scipy.signal), the other commands are listed without theirs."""
    parser = argparse.ArgumentParser(prog="upfc-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=name)
        if only is None or name == only:
            _command_module(name).add_arguments(p)
    return parser


def _command_module(name: str):
    return importlib.import_module(f"cosim.cli.{name.replace('-', '_')}")




def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    first = next((a for a in argv if not a.startswith("-")), None)
    parser = _parser(first if first in COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        if argv:
            parser.print_help()
            return 2
        args = _parser("run").parse_args(["run"])
    from plant.errors import UserInputError
    from cosim.master.errors import CosimError

    try:
        return int(_command_module(args._module).run(args) or 0)
    except (UserInputError, CosimError) as exc:
        print(f"upfc-cosim {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"upfc-cosim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
