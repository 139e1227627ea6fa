"""Point evaluators: what turns (set, FMU parameters, spreads, stop time) into sampled signals.

``get_evaluator(settings, bundle)`` returns the calling process's evaluator for those settings, created on first
use and kept for the life of the process, so a Dask worker sets up its engine once and reuses it for every point
it is given:

* ``monolithic`` -- :func:`cosim.study.monolithic.simulate`, the reference solve without FMUs (quick screens; the only
  part of the sweep that imports the physics and the controllers, lazily, through that module).
* ``cosim`` -- the co-simulation master over the FMUs of each set (:mod:`cosim.sweep.cosim_engine`): instances
  are loaded once per worker and reset between points, never reloaded.

An evaluator has one method, ``run(set_label, parameters, scales, stop, interrupt=None) -> (time, signals)`` with
``time`` in s and ``signals`` keyed ``plant.dPe2``, ``plant.dVdc``, ``plant.dw`` (pu), as
:func:`cosim.study.metrics.summarize` reads; ``interrupt`` (:class:`cosim.master.interrupts.Interrupt`) is checked
at the co-simulation's step boundaries (the monolithic solve has none: a stop request waits for its end).
"""
from __future__ import annotations

import threading
from typing import Mapping

_CACHE: dict = {}
"""(settings, bundle digest) -> evaluator: the process's state a Dask worker keeps between tasks (a task function
has no other place that survives it), so that the FMUs are loaded once per worker, not once per point."""
_CACHE_LOCK = threading.Lock()
"""Two threads of one worker must not create two evaluators (two loads of the FMUs) for the same settings."""


def get_evaluator(settings, bundle=None):
    """The process's evaluator for ``settings`` (created once; ``bundle``: the FMUs, cosim engine only)."""
    key = (settings, getattr(bundle, "digest", None))
    with _CACHE_LOCK:
        return _CACHE.get(key) or _create(key, settings, bundle)


def _create(key, settings, bundle):
    if settings.engine == "monolithic":
        evaluator = MonolithicEvaluator(settings)
    else:
        from cosim.sweep.cosim_engine import CosimEvaluator

        evaluator = CosimEvaluator(settings, bundle)
    _CACHE[key] = evaluator
    return evaluator


def clear_cache() -> None:
    """Forget every evaluator of this process (their FMU instances are freed). A long-lived process that ran a
    serial sweep (a notebook) calls it to free the FMU instances the sweep kept loaded for its next points; the
    next sweep loads them again."""
    for ev in _CACHE.values():
        close = getattr(ev, "close", None)
        if close:
            close()
    _CACHE.clear()


class MonolithicEvaluator:
    """The monolithic reference as a point evaluator; controllers and plant parameters cached per process."""

    def __init__(self, settings):
        self.settings = settings
        self._slots: dict[str, dict] = {}
        self._nominal = None

    def slots(self, set_label: str) -> dict:
        slots = self._slots.get(set_label)
        if slots is None:
            from controllers.definitions import controller_set
            from cosim.study.setspec import parse_set_spec

            spec = parse_set_spec(set_label)
            slots = {slot: (controller_set(src)[slot] if src else None) for slot, src in spec.sources().items()}
            self._slots[set_label] = slots
        return slots

    def plant_params(self, scales: Mapping[str, float]):
        from plant import PlantParams

        if self._nominal is None:
            self._nominal = PlantParams()
        changed = {k: getattr(self._nominal, k) * float(v) for k, v in scales.items() if float(v) != 1.0}
        return self._nominal.with_options(**changed) if changed else self._nominal

    def run(self, set_label: str, parameters: Mapping, scales: Mapping[str, float], stop: float, interrupt=None):
        from cosim.study.monolithic import simulate

        traj = simulate(self.slots(set_label), parameters, stop, self.settings.step, self.settings.model,
                        plant_params=self.plant_params(scales))
        return traj.time, traj.signals


def check_engine_available(settings) -> None:
    """Raise a one-line :class:`CosimError` on the client if the engine cannot run at all (before any task)."""
    if settings.engine == "cosim":
        from cosim.sweep.cosim_engine import check_available

        check_available(settings)


def prepare_bundle(settings, sets, ssp_files=None):
    """What the workers need besides the settings: for the cosim engine the FMUs of ``sets`` as an
    :class:`~cosim.sweep.cosim_engine.FmuBundle` (from ``ssp_files``, ``{set: path}``), else None."""
    if settings.engine != "cosim":
        return None
    from cosim.sweep.cosim_engine import prepare_bundle as prepare

    return prepare(settings, sets, ssp_files or {})
