"""`upfc-cosim design`: μ-synthesis (D–K iteration), reduction and μ-analysis of Kpe2 and Kvdc.

Writes the designed controllers and their μ bounds as JSON (the format ``controllers/designs/mu.json`` ships in,
which ``upfc-cosim build`` turns into the ``mu`` set's FMUs). Prints every D–K iteration and a summary table.
"""
from __future__ import annotations

import sys
from pathlib import Path

from cosim.master.errors import CosimError

DEFAULT_OUT = Path("runs") / "design" / "mu.json"


def add_arguments(parser) -> None:
    parser.add_argument("--loop", choices=("pe2", "vdc", "all"), default="all",
                        help="which loop to design (default: all; the build needs both)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"JSON file to write (default: {DEFAULT_OUT}; the shipped design is "
                             "controllers/designs/mu.json); an existing file is replaced only if it is a design")
    parser.add_argument("--P", type=float, default=None, help="design-point active power (pu, default 1.0)")
    parser.add_argument("--Q", type=float, default=None, help="design-point reactive power (pu, default 0.2)")
    parser.add_argument("--Vt", type=float, default=None, help="design-point terminal voltage (pu, default 1.032)")
    parser.add_argument("--max-iter", type=int, default=12, help="D-K iterations per loop at most (default 12)")
    parser.add_argument("--tune-seconds", type=float, default=120.0,
                        help="safety time limit in s of the fixed-order tuning of a reduced controller (0 disables tuning)")
    parser.add_argument("--robustness", action="store_true",
                        help="also tabulate mu of each loop at every loading and corner, other loop open/closed")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")


def is_design_file(path: Path) -> bool:
    """Whether ``path`` holds a design JSON as this command writes it (``controllers.mu.design.write``: an object
    with the design point and at least one designed loop), read without the design's imports."""
    import json

    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and "design_point" in data and ("kpe2" in data or "kvdc" in data)


def run(args) -> int:
    from cosim.cli.options import check_numbers
    from cosim.master.outputs import atomic_file, check_output

    check_output(args.out, "file", "--out")      # before the imports and the minutes of D-K iteration
    if args.out.is_file() and not is_design_file(args.out):
        raise CosimError(f"--out {args.out}: holds something other than a design this command wrote; expected a "
                         "new file or an earlier design JSON (it is replaced)", file=args.out)
    check_numbers(args, finite=("P", "Q"), positive=("Vt",), count=("max_iter",), non_negative=("tune_seconds",))
    from controllers.mu import design as mu_design
    from controllers.mu.errors import SynthesisError
    point = dict(mu_design.DESIGN_POINT)
    for key in ("P", "Q", "Vt"):
        if getattr(args, key) is not None:
            point[key] = float(getattr(args, key))
    from cosim.cli.plant import plant_report, warnings
    from plant import PlantParams

    # the same warning as 'plant' at this point (P < 0 motoring: an unstable plant), before minutes of D-K
    report = plant_report(PlantParams(), "nominal", point["P"], point["Q"], point["Vt"])
    for line in warnings(report, point["P"]):
        print(f"upfc-cosim design: {line}", file=sys.stderr, flush=True)
    loops = ("pe2", "vdc") if args.loop == "all" else (args.loop,)
    log = (lambda *a: None) if args.quiet else (lambda msg: print(msg, flush=True))
    log(f"design point P = {point['P']:g} pu, Q = {point['Q']:g} pu, Vt = {point['Vt']:g} pu; "
        f"weights of the paper (spec §7); Delta = three 1x1 complex blocks (eq. 34)")
    try:
        result = mu_design.design(point=point, loops=loops, max_iter=args.max_iter, log=log,
                                  tune_seconds=args.tune_seconds, robustness=args.robustness)
    except SynthesisError as exc:
        raise CosimError(f"synthesis failed: {exc}") from None
    try:
        with atomic_file(args.out) as tmp:
            mu_design.write(result, tmp)
    except OSError as exc:
        raise CosimError(f"cannot write {args.out}: {exc}") from None
    path = Path(args.out)
    print(f"\n{'loop':6s} {'full order':>10s} {'mu full':>9s} {'order':>6s} {'mu reduced':>11s} {'paper mu':>9s}  reduction")
    for loop in loops:
        d = result.loops[loop]
        print(f"{loop:6s} {d.full.n:10d} {d.mu_full.peak_upper:9.4f} {d.reduced.n:6d} {d.mu_reduced.peak_upper:11.4f} "
              f"{mu_design.PAPER_MU[loop]:9.3f}  {d.reduction}")
    st = result.checks.get("stability_reduced")
    if st:
        bad = [k for k, v in st.items() if not v["stable"]]
        print("whole loop (reduced set, damping closed): "
              + ("stable at " + ", ".join(st) if not bad else "UNSTABLE at " + ", ".join(bad)))
    table = result.checks.get("mu_table_reduced")
    if table:
        cols = list(next(iter(table.values())))
        print("\nmu of the reduced controllers, loop by loop:\n" + f"{'point':14s}" + "".join(f"{c:>20s}" for c in cols))
        for name, row in table.items():
            print(f"{name:14s}" + "".join(f"{row[c]:20.4f}" for c in cols))
    print(f"wrote {path} in {result.seconds:.1f} s")
    sys.stdout.flush()
    return 0
