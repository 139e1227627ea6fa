"""``--set`` specifications: which controller set fills each controller slot, or which slot is switched off.

Grammar (comma-separated items, spaces ignored)::

    pi                              every slot from the set 'pi'
    off                             every controller slot off (the open-loop plant)
    pi,damping=off                  a base set first, then per-slot overrides
    kpe2=pi,kvdc=published,damping=off   no base: every slot must be given

Slots are ``kpe2``, ``kvdc`` and ``damping`` (the ``plant`` slot is always there); a source is a controller set
(``published``, ``pi``, ``mu``) or ``off``. Every set carries the same damping controller, so ``damping=pi`` and
``damping=mu`` fill the slot identically. Whether a set's FMUs exist is checked later, by whoever builds them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from cosim.master.errors import CosimError
from fmus.wiring import SLOTS  # noqa: F401 - the controller slots (FMU instance names), in wiring order

SETS = ("published", "pi", "mu")
"""Controller sets (docs/contracts.md)."""

OFF = "off"
_NO_BASE = object()


@dataclass(frozen=True)
class SetSpec:
    """The source of each controller slot: a set name, or ``None`` for a slot switched off."""

    kpe2: str | None
    kvdc: str | None
    damping: str | None

    def __post_init__(self):
        for slot in SLOTS:
            source = getattr(self, slot)
            if source is not None and source not in SETS:
                raise CosimError(_unknown_source(slot, source))

    @classmethod
    def uniform(cls, source: str | None) -> "SetSpec":
        """Every slot from one set (``None``: every slot off)."""
        return cls(source, source, source)

    @classmethod
    def single_loop(cls, slot: str, source: str) -> "SetSpec":
        """Only ``slot`` closed (from ``source``), the other controller slots off: a loop-at-a-time row."""
        _check_slot(slot)
        return cls(**{s: (source if s == slot else None) for s in SLOTS})

    def sources(self) -> dict[str, str | None]:
        """Slot -> set name (``None`` = off), in :data:`SLOTS` order."""
        return {slot: getattr(self, slot) for slot in SLOTS}

    @property
    def active_slots(self) -> tuple[str, ...]:
        """Controller slots that are filled (their FMU instances exist)."""
        return tuple(s for s in SLOTS if getattr(self, s) is not None)

    @property
    def sets_used(self) -> tuple[str, ...]:
        """Distinct sets whose FMUs this spec needs."""
        return tuple(dict.fromkeys(v for v in self.sources().values() if v is not None))

    @property
    def label(self) -> str:
        """Canonical text, parsed back to the same spec: ``pi``, ``pi,damping=off``, ``kpe2=pi,kvdc=mu,damping=off``."""
        names = {s: (v or OFF) for s, v in self.sources().items()}
        if len(set(names.values())) == 1:
            return names["kpe2"]
        if names["kpe2"] == names["kvdc"]:
            return f"{names['kpe2']},damping={names['damping']}"
        return ",".join(f"{s}={v}" for s, v in names.items())

    @property
    def slug(self) -> str:
        """File-name-safe form of :attr:`label` (for ``results-<set>.csv``): ``pi``, ``pi_damping-off``."""
        return self.label.replace(",", "_").replace("=", "-")

    def __str__(self) -> str:
        return self.label


def _check_slot(slot: str) -> None:
    if slot not in SLOTS:
        hint = " (the plant is always there)" if slot == "plant" else ""
        raise CosimError(f"unknown controller slot {slot!r}{hint}; slots: {', '.join(SLOTS)}")


def _unknown_source(slot: str | None, source: str) -> str:
    where = f" for slot '{slot}'" if slot else ""
    return f"unknown controller set {source!r}{where}; sets: {', '.join(SETS)}, or '{OFF}'"


def _source(text: str, slot: str | None) -> str | None:
    if text == OFF:
        return None
    if text not in SETS:
        raise CosimError(_unknown_source(slot, text))
    return text


def parse_set_spec(text: str) -> SetSpec:
    """Parse one ``--set`` value (see the module docstring); a mistake raises a one-line :class:`CosimError`."""
    if not isinstance(text, str) or not text.strip():
        raise CosimError(f"empty --set value; give a set ({', '.join(SETS)}), '{OFF}', or slot=set items")
    items = [item.strip() for item in text.split(",")]
    if any(not item for item in items):
        raise CosimError(f"--set {text!r}: empty item between commas")
    base = _NO_BASE
    given: dict[str, str | None] = {}
    for position, item in enumerate(items):
        if "=" not in item:
            if position != 0:
                raise CosimError(f"--set {text!r}: a base set ({item!r}) may only come first, before slot=set items")
            base = _source(item, None)
            continue
        slot, _, value = (part.strip() for part in item.partition("="))
        _check_slot(slot)
        if slot in given:
            raise CosimError(f"--set {text!r}: slot '{slot}' given twice")
        given[slot] = _source(value, slot)
    if base is _NO_BASE:
        missing = [s for s in SLOTS if s not in given]
        if missing:
            raise CosimError(
                f"--set {text!r}: slot{'s' if len(missing) > 1 else ''} {', '.join(missing)} not given; "
                f"start with a base set (e.g. 'pi,{items[0]}') or give every slot"
            )
        return SetSpec(**given)
    return SetSpec(**{s: given.get(s, base) for s in SLOTS})


def parse_set_specs(texts: Iterable[str] | str | None, default: Iterable[str] = ("pi",)) -> list[SetSpec]:
    """Parse repeated ``--set`` options (one spec each); ``None`` or empty gives ``default``. Duplicates are errors."""
    if isinstance(texts, str):
        texts = [texts]
    specs = [parse_set_spec(t) for t in (list(texts or []) or list(default))]
    labels = [s.label for s in specs]
    repeated = sorted({label for label in labels if labels.count(label) > 1})
    if repeated:
        raise CosimError(f"--set {repeated[0]!r} given more than once")
    return specs
