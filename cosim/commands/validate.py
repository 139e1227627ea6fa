"""`upfc-cosim validate` (not implemented yet)."""
from __future__ import annotations

from cosim.errors import CosimError


def add_arguments(parser) -> None:
    pass


def run(args) -> int:
    raise CosimError("'upfc-cosim validate' is not implemented yet")
