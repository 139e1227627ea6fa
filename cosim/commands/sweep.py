"""`upfc-cosim sweep` (not implemented yet)."""
from __future__ import annotations

from cosim.errors import CosimError


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    raise CosimError("'upfc-cosim sweep' is not implemented yet")
