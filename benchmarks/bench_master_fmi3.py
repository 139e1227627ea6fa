"""The master's cost per FMU per macro step on the typed C test FMUs: FMI 2.0 beside FMI 3.0, same model.

    PYTHONPATH=.:tests python benchmarks/bench_master_fmi3.py [--steps 20000] [--rounds 5]

Two components ``a -> b`` of ``tests/typed_fmus`` (built with cc into a temporary folder), Jacobi, no recorder.
``real``: only y_real -> u_real connected (the hot path: one set, doStep, get per FMU); ``all``: every type
connected (Integer, Boolean, Enumeration, String too). Rounds interleaved, the fastest kept.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests"), str(ROOT / "tests" / "typed_fmus")]

import build as typed_build  # noqa: E402
from cosim.master.algorithms import make_algorithm  # noqa: E402
from cosim.master.execution import Execution  # noqa: E402
from cosim.master.ssp import read_system  # noqa: E402
from fmus_for_tests.support import ssd_text, write_ssp  # noqa: E402

INPUTS = {"u_real": 0.0, "u_int": 0, "u_bool": False, "u_string": "", "u_enum": 1}
TYPES = ("real", "int", "bool", "string", "enum")


def system(folder: Path, version: int, kinds) -> Path:
    fmu = folder / f"typed{version}.fmu"
    conns = [("a", f"y_{k}", "b", f"u_{k}") for k in kinds]
    inputs = {**INPUTS, **({"u_f32": 0.0} if version == 3 else {})}
    params = {"a": dict(inputs), "b": {k: v for k, v in inputs.items() if k[2:] not in kinds}}
    name = f"v{version}-{'-'.join(kinds)}.ssp"
    return write_ssp(folder / name, ssd_text({"a": fmu.name, "b": fmu.name}, conns, params), {fmu.name: fmu})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for v in (2, 3):
            typed_build.build_fmu(folder, v)
        cases = {f"FMI {v}.0 {label}": system(folder, v, kinds)
                 for label, kinds in (("real", ("real",)), ("all", TYPES)) for v in (2, 3)}
        executions = {k: Execution(read_system(p)) for k, p in cases.items()}
        best = {k: float("inf") for k in cases}
        h = 1e-3
        for _ in range(args.rounds):
            for k, ex in executions.items():
                t0 = time.perf_counter()
                ex.run(make_algorithm("jacobi"), step=h, stop=args.steps * h)
                best[k] = min(best[k], time.perf_counter() - t0)
        for ex in executions.values():
            ex.close()
    print(f"{args.steps} macro steps, fastest of {args.rounds} rounds, two typed FMUs a -> b, Jacobi")
    for k, s in best.items():
        print(f"  {k:<16} {1e6 * s / args.steps / 2:8.2f} us/FMU/step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
