"""Units of SSP connectors and FMU variables, and the conversion between two of them.

A unit is what SSD's ``ssd:Units`` or an FMU's ``UnitDefinitions`` define: its SI base-unit exponents and
``value_in_base = factor * value + offset``. Two units convert into each other when their exponents agree.
"""
from __future__ import annotations

from dataclasses import dataclass

from cosim.master.errors import CosimError

BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
"""The base units, in the order of :attr:`Unit.exponents` (SSP 1.0 and FMI's BaseUnit attributes)."""


@dataclass(frozen=True)
class Unit:
    """A unit defined by SSD's ``ssd:Units`` or an FMU's ``UnitDefinitions``: its SI base-unit exponents
    (kg, m, s, A, K, mol, cd, rad) and ``value_in_base = factor * value + offset``."""

    name: str
    exponents: tuple[int, ...]
    factor: float = 1.0
    offset: float = 0.0


def conversion(source: Unit | None, target: Unit | None, where: str, facts, names) -> tuple[float, float]:
    """(a, b) with value in ``target`` = a * value in ``source`` + b; refused (:class:`CosimError` with ``facts``)
    unless both are defined and share a base unit. ``names``: the two unit names, for the message."""
    if source is None or target is None:
        missing = " and ".join(f"'{n}'" for n, u in zip(names, (source, target)) if u is None)
        raise CosimError(f"{where}, and {missing} is not defined (ssd:Units or the FMU's UnitDefinitions), so "
                         f"they cannot be converted", **facts)
    if source.exponents != target.exponents:
        raise CosimError(f"{where}, which have different base units ({base_of(source)} and {base_of(target)})",
                         **facts)
    return source.factor / target.factor, (source.offset - target.offset) / target.factor


def base_of(unit: Unit) -> str:
    """The unit's base units as text, e.g. ``m^2*s^-1`` (``1`` for a dimensionless one)."""
    return "*".join(f"{n}^{e}" if e != 1 else n for n, e in zip(BASE_UNITS, unit.exponents) if e) or "1"


__all__ = ["BASE_UNITS", "Unit", "conversion", "base_of"]
