"""Prints the tables of docs/plant.md: ``python docs/plant_tables.py`` (from the repository root)."""
from __future__ import annotations

import math

from controllers.definitions import controller_set
from cosim.study.monolithic import _controllers, closed_loop_matrices, plant_setup
from plant import LOADINGS, PlantParams, linearise, operating_point
from plant.linear import electromechanical_mode

CONVENTIONS = [
    ("default", {}), ("series drop (A3)", dict(series="drop")), ("line 1 from bus E (A1)", dict(topology="bus-e")),
    ("single line (A1)", dict(topology="single")), ("angles in rotor frame (A4)", dict(angle_reference="rotor")),
    ("fitted x_tl=1.312, x_BV=0.971 (A2)", dict(x_tl=1.312, x_BV=0.971)),
    ("swapped x_tl=1.0, x_BV=1.3 (A2)", dict(x_tl=1.0, x_BV=1.3)), ("60 Hz (A6)", dict(f0=60.0)),
]


def main() -> None:
    p = PlantParams()
    print("| loading | P | Q | δ (deg) | δE (deg) | mE | Vb | Pe2 | EM mode, open loop (Hz, ζ) "
          "| with the damping controller (Hz, ζ) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    damping = {"damping": controller_set("pi")["damping"]}
    for code, name in enumerate(LOADINGS):
        op = operating_point(p, load=name)
        m = linearise(p, op).electromechanical_mode()
        pp, opp, _ = plant_setup({"plant.load": code})
        Acl, *_ = closed_loop_matrices(pp, opp, _controllers(damping, {}))
        m2 = electromechanical_mode(Acl)
        print(f"| {name} | {op.loading.P} | {op.loading.Q} | {math.degrees(op.delta):.2f} | "
              f"{math.degrees(op.deltaE):.2f} | {op.mE:.4f} | {op.Vb:.4f} | {op.Pe2:.4f} | "
              f"{m['frequency_hz']:.3f}, {m['damping_ratio']:.5f} | {m2['frequency_hz']:.3f}, "
              f"{m2['damping_ratio']:.3f} |")
    print()
    print("| convention (nominal loading) | δ (deg) | δE (deg) | Vb (pu) | EM mode (Hz) |")
    print("|---|---|---|---|---|")
    for label, opts in CONVENTIONS:
        pp = PlantParams(**opts)
        op = operating_point(pp)
        m = linearise(pp, op).electromechanical_mode()
        print(f"| {label} | {math.degrees(op.delta):.2f} | {math.degrees(op.deltaE):.2f} | {op.Vb:.4f} | "
              f"{m['frequency_hz']:.3f} |")


if __name__ == "__main__":
    main()
