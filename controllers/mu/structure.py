"""Uncertainty block structures Δ = blockdiag(Δ1, …, Δm) of square blocks.

Block i is ``sizes[i]`` × ``sizes[i]``, complex full (type 2) or real scalar (type 1, size 1) — the structures
slycot's ab13md accepts. The D-scales that commute with Δ are d_i·I on block i; by convention the last block's
scale is fixed to 1 (a common factor of D does not change D·M·D⁻¹).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BlockStructure:
    sizes: tuple[int, ...]
    types: tuple[int, ...]

    def __post_init__(self):
        if len(self.sizes) != len(self.types) or not self.sizes:
            raise ValueError("block structure: give one type per block and at least one block")
        for s, t in zip(self.sizes, self.types):
            if s < 1 or t not in (1, 2) or (t == 1 and s != 1):
                raise ValueError(f"block structure: invalid block (size {s}, type {t}); real blocks must be 1x1")

    @classmethod
    def complex(cls, sizes) -> "BlockStructure":
        """Complex full blocks of the given sizes."""
        sizes = tuple(int(s) for s in sizes)
        return cls(sizes, (2,) * len(sizes))

    @property
    def n(self) -> int:
        return int(sum(self.sizes))

    @property
    def nblocks(self) -> int:
        return len(self.sizes)

    def slices(self) -> list[slice]:
        out, i = [], 0
        for s in self.sizes:
            out.append(slice(i, i + s))
            i += s
        return out

    def expand(self, d_blocks) -> np.ndarray:
        """Per-channel vector from one value per block (length n)."""
        d_blocks = np.asarray(d_blocks)
        return np.repeat(d_blocks, self.sizes, axis=-1)

    def all_complex_full(self) -> bool:
        return all(t == 2 for t in self.types)

    def is_exact(self) -> bool:
        """μ equals its D-scaled upper bound: complex full blocks with at most three blocks (Doyle 1982)."""
        return self.all_complex_full() and self.nblocks <= 3
