"""`upfc-cosim build`: write one FMU per component and one SSP file per controller set.

A thin shell over :func:`fmus.builder.build`; outputs that are up to date are kept.
"""
from __future__ import annotations

from pathlib import Path

from cosim.study.runner import DEFAULT_FMU_DIR as DEFAULT_OUT


def add_arguments(parser) -> None:
    parser.add_argument("--set", dest="sets", action="append", choices=("published", "pi", "mu"),
                        help="controller set to build (repeatable; default: every available set)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--force", action="store_true", help="rebuild even what is up to date")
    parser.add_argument("--quiet", action="store_true", help="print only the summary line")


def run(args) -> int:
    from cosim.master.outputs import check_output, created_folders

    check_output(args.out, "folder", "--out")
    from fmus.builder import build

    log = None if args.quiet else (lambda msg: print(f"  {msg}", flush=True))
    with created_folders(args.out):       # a failed build leaves no empty folder behind
        result = build(args.out, sets=args.sets, force=args.force, log=log)
    print(f"{len(result.fmus)} FMUs and {len(result.ssp)} SSP files in {result.out_dir} "
          f"({len(result.built)} written, {len(result.skipped)} up to date): "
          + ", ".join(sorted(p.name for p in [*result.fmus.values(), *result.ssp.values()])))
    return 0
