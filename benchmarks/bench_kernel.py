"""Per-step cost of the LTI stepping kernel against a NumPy matrix-vector step, for every controller.

Run: PYTHONPATH=. python benchmarks/bench_kernel.py
Prints microseconds per step (state update + output with feed-through) and the ratio to the NumPy baseline.
"""
from __future__ import annotations

import time

import numpy as np

from controllers.definitions import controller_set
from controllers.lti_kernel import LtiKernel, zoh_discretise

N = 100_000
H = 1e-3


def per_step(fn, n=N) -> float:
    fn(0.1)
    t0 = time.perf_counter()
    for _ in range(n):
        fn(0.1)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    print(f"{'controller':22s} {'order':>5s} {'kernel us':>10s} {'numpy us':>10s} {'ratio':>6s}")
    for set_name, slot in (("published", "kpe2"), ("published", "kvdc"), ("pi", "kpe2"), ("pi", "damping")):
        A, B, C, D = controller_set(set_name)[slot].matrices
        k = LtiKernel(A, B, C, D)
        k.prepare(H)

        def kernel_step(u):
            k.step(u, H)
            return k.output(u)

        Ad, Bd = zoh_discretise(A, B, H)
        b, c, d = Bd[:, 0], C[0], float(D[0, 0])
        x = np.zeros(A.shape[0])

        def numpy_step(u):
            nonlocal x
            x = Ad @ x + b * u
            return float(c @ x) + d * u

        tk, tn = per_step(kernel_step), per_step(numpy_step)
        print(f"{set_name + '/' + slot:22s} {A.shape[0]:5d} {tk:10.2f} {tn:10.2f} {tn / tk:6.1f}x")
    t0 = time.perf_counter()
    LtiKernel(*controller_set("published")["kvdc"].matrices).prepare(H)
    print(f"set-up (expm + code generation) for one new step length: {(time.perf_counter() - t0) * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
