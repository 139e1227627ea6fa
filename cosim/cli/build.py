"""`upfc-cosim build`: write one FMU per component and one SSP file per controller set, for each kind.

A thin shell over :func:`fmus.builder.build`; outputs that are up to date are kept. The layout
(``OUT/native/``, ``OUT/native-fmi3/``, ``OUT/python/``) is :mod:`fmus.kinds`'.
"""
from __future__ import annotations

import sys
from pathlib import Path

from cosim.study.runner import DEFAULT_FMU_DIR as DEFAULT_OUT


def add_arguments(parser) -> None:
    parser.add_argument("--set", dest="sets", action="append", choices=("published", "pi", "mu"),
                        help="controller set to build (repeatable; default: every available set)")
    from fmus.kinds import KINDS

    parser.add_argument("--kind", action="append", choices=KINDS,
                        help="FMU kind to build (repeatable; default all three: native (FMI 2.0) and native-fmi3 "
                             "(FMI 3.0) need a C compiler)")
    parser.add_argument("--cross", action="store_true",
                        help="native binaries for every platform (linux64, aarch64-linux, win64, darwin64, "
                             "aarch64-darwin) with the ziglang package's compiler: pip install \"upfc-cosim[cross]\"")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"output folder; each kind goes into OUT/<kind>/ (default {DEFAULT_OUT}); a folder "
                             "holding anything but builds is refused")
    parser.add_argument("--force", action="store_true", help="rebuild even what is up to date")
    parser.add_argument("--quiet", action="store_true", help="print only the summary line")


def run(args) -> int:
    from cosim.master.errors import CosimError
    from cosim.master.outputs import check_output, created_folders
    from fmus.kinds import BUILD_FILES, KINDS, NATIVE_KINDS, compiler_available

    # a folder of other things (a run's, whose case SSP files would be overwritten) is refused, as run/report do
    check_output(args.out, "folder", "--out", owned=(*KINDS, *BUILD_FILES), replaced=False)
    for kind in KINDS:
        if (args.out / kind).is_dir():
            check_output(args.out / kind, "folder", "--out", owned=BUILD_FILES, replaced=False)
    kinds = list(dict.fromkeys(args.kind or KINDS))
    native = [k for k in kinds if k in NATIVE_KINDS]
    if args.cross and not native:
        raise CosimError("--cross builds native binaries: it needs --kind native or native-fmi3 (or no --kind)")
    if native and not args.cross and not compiler_available():
        if args.kind:
            raise CosimError(f"--kind {native[0]}: no C compiler found ($CC, cc, gcc or clang on PATH)")
        print("build: no C compiler found ($CC, cc, gcc or clang on PATH): building the python kind only",
              file=sys.stderr)
        kinds = [k for k in kinds if k not in NATIVE_KINDS]
    from fmus.builder import build

    log = None if args.quiet else (lambda msg: print(f"  {msg}", flush=True))
    with created_folders(args.out):       # a failed build leaves no empty folder behind
        for kind in kinds:
            result = build(args.out / kind, sets=args.sets, force=args.force, log=log, kind=kind,
                           cross=args.cross and kind in NATIVE_KINDS)
            print(f"{kind}: {len(result.fmus)} FMUs and {len(result.ssp)} SSP files in {result.out_dir} "
                  f"({len(result.built)} written, {len(result.skipped)} up to date): "
                  + ", ".join(sorted(p.name for p in [*result.fmus.values(), *result.ssp.values()])))
    return 0
