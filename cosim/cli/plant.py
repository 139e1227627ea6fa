"""``upfc-cosim plant``: operating point, Heffron-Phillips constants, A/B/C/D and modes of the plant.

The model is documented in ``docs/model.md``. An operating point whose linearisation has an eigenvalue with
positive real part (e.g. P < 0, the machine motoring) is printed with a warning line on stderr naming it, not
refused: the linear analysis of such a point is valid and its unstable mode is the answer.
"""
from __future__ import annotations

import json
import sys

import numpy as np

from plant import LOADINGS, PlantParams, linearise, operating_point
from plant.linear import INPUT_NAMES, STATE_NAMES
from plant.params import ANGLE_REFERENCES, OFF_NOMINAL_RULES, PE2_LOCATIONS, SERIES_CONVENTIONS, TOPOLOGIES


def add_arguments(parser) -> None:
    parser.add_argument("--load", default="nominal", metavar="NAME",
                        help="loading of Table 2: " + ", ".join(LOADINGS) + " (default nominal)")
    parser.add_argument("--P", type=float, help="active power at the terminal (pu), overrides --load")
    parser.add_argument("--Q", type=float, help="reactive power at the terminal (pu), overrides --load")
    parser.add_argument("--Vt", type=float, help="terminal voltage magnitude (pu), overrides --load")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    add_plant_options(parser)


def add_plant_options(parser) -> None:
    """The assumption options A1-A9 as flags, shared by every command that builds a plant."""
    g = parser.add_argument_group("plant conventions (docs/model.md §8)")
    g.add_argument("--topology", default="terminal", help="A1: " + " | ".join(TOPOLOGIES))
    g.add_argument("--series", default="rise", help="A3: series source " + " | ".join(SERIES_CONVENTIONS))
    g.add_argument("--angle-reference", default="infinite-bus", help="A4: " + " | ".join(ANGLE_REFERENCES))
    g.add_argument("--x-tl", type=float, default=1.3, help="A2: line 1 reactance (pu)")
    g.add_argument("--x-BV", type=float, default=1.0, help="A2: line 2 reactance (pu)")
    g.add_argument("--f0", type=float, default=50.0, help="A6: nominal frequency (Hz)")
    g.add_argument("--pe2-location", default="infinite-bus", help="A7: " + " | ".join(PE2_LOCATIONS))
    g.add_argument("--off-nominal", default="fix-Vb", help="A9: " + " | ".join(OFF_NOMINAL_RULES))


def params_from_args(args) -> PlantParams:
    return PlantParams(topology=args.topology, series=args.series, angle_reference=args.angle_reference,
                       x_tl=args.x_tl, x_BV=args.x_BV, f0=args.f0, pe2_location=args.pe2_location,
                       off_nominal=args.off_nominal)


def plant_report(params: PlantParams, load: str, P=None, Q=None, Vt=None) -> dict:
    """Everything ``plant --json`` prints, as plain Python data."""
    op = operating_point(params, load=load, P=P, Q=Q, Vt=Vt)
    lin = linearise(params, op)
    eig = lin.eigenvalues()
    eig = eig[np.lexsort((eig.imag, eig.real))]
    mode = lin.electromechanical_mode()
    return {
        "operating_point": {k: float(v) for k, v in op.as_dict().items()},
        "K": lin.K,
        "A": lin.A.tolist(),
        "B": lin.B.tolist(),
        "C": {"Pe2": lin.C[0].tolist(), "Vdc": lin.C[1].tolist()},
        "D": {"Pe2": lin.D[0].tolist(), "Vdc": lin.D[1].tolist()},
        "eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
        "electromechanical_mode": {"frequency_hz": float(mode["frequency_hz"]),
                                   "damping_ratio": float(mode["damping_ratio"])},
    }


def warnings(report: dict, P: float) -> list[str]:
    """The warning line for a point whose linearisation has eigenvalues with positive real part (1/s), saying
    why when P (pu) < 0: the machine is motoring. Empty for a stable point."""
    unstable = [(re_, im) for re_, im in report["eigenvalues"] if re_ > 0]
    if not unstable:
        return []
    eigs = ", ".join(f"{re_:.5g}{im:+.5g}j" for re_, im in unstable)
    why = (f"P = {P:g} pu < 0 is motoring (the machine absorbs active power), outside the study's generating "
           "region; " if P < 0 else "")
    return [f"warning: {why}the linearised plant is unstable at this point (eigenvalue {eigs} 1/s)"]


def _table(report: dict, title: str) -> str:
    op = report["operating_point"]
    lines = [title, "", "Operating point"]
    units = {"delta_deg": "deg", "deltaE_deg": "deg", "deltaB_deg": "deg"}
    for k, v in op.items():
        lines.append(f"  {k:<11} {v:>12.6f} {units.get(k, 'pu')}")
    lines += ["", "Heffron-Phillips and UPFC constants"]
    keys = list(report["K"])
    for i in range(0, len(keys), 4):
        lines.append("  " + "  ".join(f"{k:<5}{report['K'][k]:>11.5f}" for k in keys[i:i + 4]))

    def matrix(name, rows, cols):
        out = ["", f"{name}  (rows {', '.join(rows)}; columns {', '.join(cols)})"]
        for r, row in zip(rows, report[name] if isinstance(report[name], list) else report[name].values()):
            out.append(f"  {r:<6}" + "".join(f"{v:>12.5f}" for v in row))
        return out

    lines += matrix("A", STATE_NAMES, STATE_NAMES)
    lines += matrix("B", STATE_NAMES, INPUT_NAMES)
    lines += matrix("C", ("Pe2", "Vdc"), STATE_NAMES)
    lines += matrix("D", ("Pe2", "Vdc"), INPUT_NAMES)
    lines += ["", "Eigenvalues (1/s)"]
    for re_, im in report["eigenvalues"]:
        lines.append(f"  {re_:>11.5f} {'+' if im >= 0 else '-'} {abs(im):.5f}j")
    mode = report["electromechanical_mode"]
    lines += ["", f"Electromechanical mode: {mode['frequency_hz']:.4f} Hz, damping ratio "
                  f"{mode['damping_ratio']:.5f}"]
    return "\n".join(lines)


def run(args) -> int:
    from cosim.cli.options import check_numbers

    check_numbers(args, finite=("P", "Q"), positive=("Vt",))   # x_tl, x_BV, f0: PlantParams checks them
    params = params_from_args(args)
    report = plant_report(params, args.load, args.P, args.Q, args.Vt)
    for line in warnings(report, args.P if args.P is not None else LOADINGS[args.load].P):
        print(f"upfc-cosim plant: {line}", file=sys.stderr)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        lp = report["operating_point"]
        name = args.load if args.P is None and args.Q is None and args.Vt is None else "custom"
        print(_table(report, f"SMIB + UPFC plant at the {name} loading (delta = {lp['delta_deg']:.3f} deg, "
                             f"Vb = {lp['Vb']:.5f} pu)"))
    return 0


