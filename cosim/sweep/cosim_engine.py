"""The co-simulation engine of the sweep: each point a co-simulation of the FMUs through the master.

Not wired yet: the master (``cosim.execution``) has not landed on this branch.
"""
from __future__ import annotations

from cosim.errors import CosimError


def check_available(settings) -> None:
    try:
        import cosim.execution  # noqa: F401
        import cosim.ssp  # noqa: F401
    except ImportError:
        raise CosimError("--engine cosim needs the co-simulation master, which is not installed in this version; "
                         "use --engine monolithic") from None


class CosimEvaluator:
    def __init__(self, settings, bundle):
        check_available(settings)
        raise CosimError("--engine cosim is not wired to the master yet; use --engine monolithic")


def prepare_bundle(settings, sets, fmu_dir):
    check_available(settings)
