"""``--kind native|native-fmi3|python``: which kind of FMU a command runs, and the folder of that kind (:mod:`fmus.kinds`)."""
from __future__ import annotations

from pathlib import Path


def add_kind_argument(parser) -> None:
    from fmus.kinds import KINDS

    parser.add_argument("--kind", choices=KINDS, default=None,
                        help="FMU kind: native (C, FMI 2.0; the default where it was built or a C compiler "
                             "exists), native-fmi3 (the same C models under FMI 3.0) or python (pythonfmu); the FMUs "
                             "are in FMU_DIR/<kind>/")


def resolve_fmu_dir(args) -> Path:
    """Point ``args.fmu_dir`` at the folder of one kind and set ``args.kind``; returns that folder."""
    from fmus.kinds import resolve

    args.fmu_dir, args.kind = resolve(args.fmu_dir, getattr(args, "kind", None))
    return args.fmu_dir
