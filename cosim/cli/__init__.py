"""``upfc-cosim`` command line: a thin shell over the libraries.

Each subcommand lives in ``cosim/cli/<name>.py`` with ``add_arguments(parser)`` and ``run(args) -> int``;
modules are imported only when their command runs, so ``upfc-cosim plant`` never loads FMPy or Dask.
Usage errors (:class:`Parser`) and user mistakes (:class:`plant.errors.UserInputError`,
:class:`cosim.master.errors.CosimError`) print one line on stderr and exit 2; nothing already computed is deleted. Ctrl-C and SIGTERM stop every command at its next step
boundary (:mod:`cosim.master.interrupts`; commands get the process's :class:`~cosim.master.interrupts.Interrupt`
as ``args.interrupt``) with one line, "interrupted at t = ... s" where a simulation time exists, and exit 130.
"""
from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys

COMMANDS = {
    "plant": "operating point, Heffron-Phillips constants, A/B/C/D and modes of the SMIB + UPFC plant",
    "build": "write one FMU per component and one SSP file per controller set",
    "validate": "validate every FMU and SSP file in a folder",
    "run": "co-simulate a scenario (or solve it monolithically) and write results, summary and plots",
    "design": "mu-synthesis (D-K iteration), reduction and mu-analysis of Kpe2 and Kvdc",
    "report": "run every scenario for every set and write one report",
    "sweep": "many co-simulations over the uncertainty region, on Dask",
    "cache": "where the FMU/SSP unzip cache lives, its size, and 'cache clear' to empty it",
}


class Parser(argparse.ArgumentParser):
    """argparse with the command line's conventions, for the program and (``add_subparsers`` makes its parsers of
    the parent's class) every subcommand:

    - a usage error is ONE line on stderr, ``upfc-cosim <command>: error: <what>``, exit 2 (argparse's own prints
      the whole usage first); ``--help`` still prints the full help and exits 0;
    - a negative number is a value, not an option: ``--step -1e-3``, ``--stop -inf`` (and a range such as
      ``--P -0.2:1``, a grid such as ``--grid -1x2``) reach the command's own check
      (:func:`cosim.cli.options.check_numbers`, the sweep's range and grid parsers) and its one-line message. argparse takes only ``-5`` and ``-0.5`` for numbers (``-1e-3`` would be "expected one argument");
      no option of these commands looks like a number.
    """

    _NUMBER = r"(?:\d+\.?\d*(?:e[-+]?\d+)?|\.\d+(?:e[-+]?\d+)?|inf|infinity|nan)"
    NEGATIVE_NUMBER = re.compile(rf"^-{_NUMBER}(?:[:,xX*][-+]?{_NUMBER})?$", re.IGNORECASE)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self.NEGATIVE_NUMBER   # what argparse asks "is this a number?"
        self.commands: dict[str, Parser] = {}                    # the program's: name -> the command's parser

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but arguments the command does not know are the command's usage error, not the
        program's (``upfc-cosim run: error: unrecognized arguments: ...``)."""
        args, extra = self.parse_known_args(args, namespace)
        if extra:
            command = self.commands.get(getattr(args, "command", None), self)
            command.error(f"unrecognized arguments: {' '.join(extra)}")
        return args


def _parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only`` the options of that command alone are loaded (its module's imports cost up to
    2 s: python-control, scipy.signal), the other commands are listed without theirs."""
    parser = Parser(prog="upfc-cosim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        p = parser.commands[name] = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=name)
        if only is None or name == only:
            _command_module(name).add_arguments(p)
    return parser


def _command_module(name: str):
    return importlib.import_module(f"cosim.cli.{name.replace('-', '_')}")




BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def _one_blas_thread() -> None:
    """One BLAS thread per process unless the user set one: every matrix the commands form is small (at most a few
    hundred rows), the two sets of a run and a sweep's points already run in parallel processes, and OpenBLAS's
    default thread per core then only spin-waits (the stability check's 166 x 333 SVD took 2.7 s instead of 16 ms
    on a loaded 2-core machine). Must run before NumPy is imported; the commands' worker processes inherit it."""
    import os

    if "numpy" not in sys.modules:
        for name in BLAS_THREAD_VARIABLES:
            os.environ.setdefault(name, "1")


def main(argv: list[str] | None = None) -> int:
    """Run the command ``argv`` (default: this program's arguments); returns the exit code.

    Called with ``argv`` (in-process, tests) the previous signal handlers are restored on return. Called as the
    program, SIGINT and SIGTERM are ignored once the exit code is known: Python resets its own handlers to the
    default while the interpreter shuts down, so a second Ctrl-C then would kill the process (exit -2) instead of
    letting it exit 130.
    """
    as_program = argv is None
    if as_program:
        _one_blas_thread()
    argv = sys.argv[1:] if argv is None else argv
    first = next((a for a in argv if not a.startswith("-")), None)
    try:  # Ctrl-C before the command's own handler is installed (its options' modules load first): Python's
        parser = _parser(first if first in COMMANDS else None)
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            if argv:
                parser.error(f"expected a command ({', '.join(COMMANDS)}); see upfc-cosim --help")
            args = _parser("run").parse_args(["run"])
        from cosim.master.errors import CosimError, Interrupted
        from cosim.master.interrupts import Interrupt, describe, ignore_signals, install
    except SystemExit as exc:  # --help (0) or a usage error (2, its one line already printed)
        return exc.code if isinstance(exc.code, int) else 2
    except KeyboardInterrupt:   # own KeyboardInterrupt: nothing has started, nothing to clean up
        print(f"upfc-cosim{' ' + first if first in COMMANDS else ''}: interrupted", file=sys.stderr, flush=True)
        if as_program:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        return 130

    args.interrupt = Interrupt()
    restore = install(args.interrupt)
    try:
        from plant.errors import UserInputError

        try:
            code = int(_command_module(args._module).run(args) or 0)
            args.interrupt.check()  # a request that came in while nothing checked it (validate's libcosim runs)
            return code
        except (UserInputError, CosimError) as exc:
            if args.interrupt.requested:  # the error is what the interrupt did to the work
                raise Interrupted(signum=args.interrupt.signum) from None
            print(f"upfc-cosim {args.command}: error: {exc}", file=sys.stderr)
            return 2
    except KeyboardInterrupt as exc:
        message = describe(exc) if isinstance(exc, Interrupted) else "interrupted"
        print(f"upfc-cosim {args.command}: {message}", file=sys.stderr, flush=True)
        return 130
    finally:
        restore()
        if as_program:
            ignore_signals()


if __name__ == "__main__":
    sys.exit(main())
