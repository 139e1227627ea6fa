"""`upfc-cosim validate [DIR]`: validate every FMU and SSP file in DIR; exit 1 if any check fails.

Checks (see :mod:`fmus.validation`): FMPy's full FMI validation, the cross-check data beside each FMU (FMPy's
band and a tight allclose), the SSP schema and wiring, and a run of each SSP file in libcosim.
"""
from __future__ import annotations

from pathlib import Path

from cosim.master.errors import CosimError
from cosim.study.runner import DEFAULT_FMU_DIR


def add_arguments(parser) -> None:
    parser.add_argument("dir", nargs="?", type=Path, default=DEFAULT_FMU_DIR,
                        help=f"folder written by 'upfc-cosim build' (default {DEFAULT_FMU_DIR})")
    parser.add_argument("--no-libcosim", action="store_true", help="skip the runs in libcosim")


def run(args) -> int:
    from fmus.validation import validate_dir

    if not args.dir.is_dir():
        raise CosimError(f"{args.dir} is not a folder (run 'upfc-cosim build --out {args.dir}' first)")
    report = validate_dir(args.dir, libcosim=not args.no_libcosim, log=lambda c: print(c.line(), flush=True))
    failed = [c for c in report.checks if not c.ok]
    print(f"validate: {len(report.checks) - len(failed)} checks passed, {len(failed)} checks failed")
    return 0 if report.ok else 1
