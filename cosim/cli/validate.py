"""`upfc-cosim validate [DIR]`: validate every FMU and SSP file in DIR; exit 1 if any check fails.

Checks (see :mod:`fmus.validation`): FMPy's full FMI validation, the cross-check data beside each FMU (FMPy's
band and a tight allclose), the SSP schema, wiring and connector units, and a run of each SSP file in libcosim to
its stop time, compared with the master's Jacobi run. A file that cannot be read fails its own checks; the others
are still checked. Passed checks go to stdout, failed ones to stderr; ``--json`` writes the per-file results as
one JSON document on stdout instead of the passed lines.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from cosim.master.errors import CosimError
from cosim.study.runner import DEFAULT_FMU_DIR


def add_arguments(parser) -> None:
    parser.add_argument("dir", nargs="?", type=Path, default=DEFAULT_FMU_DIR,
                        help=f"folder written by 'upfc-cosim build' (default {DEFAULT_FMU_DIR})")
    parser.add_argument("--no-libcosim", action="store_true", help="skip the runs in libcosim")
    parser.add_argument("--json", action="store_true",
                        help="print the results per file as JSON on stdout (failures still on stderr)")


def _printer(as_json: bool, interrupt=None):
    def say(check) -> None:
        if interrupt is not None:
            interrupt.check()   # Ctrl-C: stop before the next line (a check it cut short is not a FAIL)
        if not check.ok and not check.skipped:
            print(check.line(), file=sys.stderr, flush=True)
        elif not as_json:
            print(check.line(), flush=True)
    return say


def run(args) -> int:
    from cosim.master.cache import check_environment
    from fmus.validation import validate_dir

    if not args.dir.is_dir():
        raise CosimError(f"{args.dir} is not a folder (run 'upfc-cosim build --out {args.dir}' first)")
    check_environment()
    report = validate_dir(args.dir, libcosim=not args.no_libcosim, log=_printer(args.json, getattr(args, "interrupt", None)))
    summary = report.as_dict()
    line = f"validate: {summary['passed']} checks passed, {summary['failed']} checks failed" + \
           (f", {summary['skipped']} skipped" if summary["skipped"] else "")
    if args.json:
        print(json.dumps(summary, indent=1))
        print(line, file=sys.stderr)
    else:
        print(line, file=sys.stdout if report.ok else sys.stderr)
    return 0 if report.ok else 1
