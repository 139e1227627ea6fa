"""The sweep's co-simulation engine: every point a run of a set's SSP file through the master, FMUs reused.

How the FMUs reach a worker: **shipped with the work**. The client reads each set's ``.ssp`` archive (the SSD and
its FMUs, self-contained: the FMUs bundle the physics they need) into an :class:`FmuBundle`, named by the SHA-256
of its contents. The runner scatters the bundle to every worker once (``client.scatter(..., broadcast=True)``)
and hands each task a reference to it, so the bytes cross the network once per worker, not once per point. A
worker unpacks each archive into the bounded unzip cache (:func:`cosim.master.ssp.unpack_bytes`: once per machine
and content, the entry a file of the same bytes gets, shared by concurrent workers; never in ``$TMPDIR``) and
reads the set from there. A remote worker
therefore needs upfc-cosim (the sweep code, the same version, checked before the sweep), and for the FMUs nothing
more (the native kind is C; the Python kind needs NumPy only), but no build of its own and no shared file system:
it runs exactly the client's FMUs.

Threads: the instances of a process serve one point at a time (a lock), so a worker with several threads is
safe but no faster; start workers with one thread each (``dask worker --nthreads 1 --nworkers N``).

Several builds in one worker: the builder gives the Python modules inside each FMU content-addressed names, so
a worker that ran one build of the FMUs runs a rebuilt one with its own code (pythonfmu resolves slave classes
through ``sys.modules``); a long-lived cluster needs no restart between sweeps.

Reuse: each worker keeps one :class:`cosim.master.execution.Execution` per set (its FMU instances loaded once) and
starts every point with the master's reset (``fmi2Reset``), never by loading the FMUs again. After a failed
point the set's execution is closed and loaded afresh for the next one, so a broken instance cannot poison the
points after it.

Spreads: a multiplier ``s`` on plant parameter ``x`` sets the plant FMU's parameter ``plant.x`` to ``s`` times its
nominal value, the start value in the plant FMU's modelDescription.xml (the master knows the FMU only through
FMI). This module imports neither the physics nor the controllers.
"""
from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from cosim.master.errors import CosimError

OBSERVED = ("plant.dPe2", "plant.dVdc", "plant.dw")
"""Plant outputs recorded on every macro step (pu): what the indices of summary.json read."""


def default_algorithm() -> str:
    """The master's default co-simulation algorithm (:data:`cosim.master.DEFAULT_ALGORITHM`)."""
    from cosim.master.master import DEFAULT_ALGORITHM

    return DEFAULT_ALGORITHM


def check_available(settings) -> None:
    """Raise a one-line CosimError if the co-simulation master is not importable here."""
    try:
        import cosim.master.algorithms  # noqa: F401
        import cosim.master.execution  # noqa: F401
        import cosim.master.observers  # noqa: F401
        import cosim.master.ssp  # noqa: F401
    except ImportError as exc:
        raise CosimError(f"--engine cosim needs the co-simulation master ({exc}); use --engine monolithic") \
            from None
    if settings.algorithm is not None:
        from cosim.master.algorithms import make_algorithm

        make_algorithm(settings.algorithm)      # an unknown name is a one-line error now, not one per point


def check_sets(sets) -> None:
    """The cosim engine runs whole controller sets (one SSP file each), not per-slot overrides."""
    from cosim.study.setspec import SETS

    odd = [s for s in sets if s not in SETS]
    if odd:
        raise CosimError(f"--engine cosim runs whole controller sets ({', '.join(SETS)}), one SSP file each; "
                         f"{odd[0]!r} mixes or switches off slots: use --engine monolithic for that")


@dataclass(frozen=True)
class FmuBundle:
    """The SSP archives of the sweep's sets, as bytes, named by their content hash (what workers receive)."""

    digest: str
    files: tuple[tuple[str, bytes], ...]

    @classmethod
    def from_files(cls, ssp_files: Mapping[str, str | Path]) -> "FmuBundle":
        h = hashlib.sha256()
        files = []
        for set_name in sorted(ssp_files):
            path = Path(ssp_files[set_name])
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise CosimError(f"{path}: cannot read the SSP file of set '{set_name}': {exc.strerror}") from None
            h.update(set_name.encode() + b"\0" + hashlib.sha256(data).digest())
            files.append((set_name, data))
        return cls(h.hexdigest()[:16], tuple(files))

    @property
    def sets(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.files)

    def materialize(self) -> dict[str, Path]:
        """Unpack each set's archive into the unzip cache (marked as used by this process, so never evicted while
        it runs; see :mod:`cosim.master.cache`); returns set -> the unpacked SSP folder."""
        from cosim.master.ssp import unpack_bytes

        return {name: unpack_bytes(data, name) for name, data in self.files}


def prepare_bundle(settings, sets, ssp_files: Mapping[str, str | Path]) -> FmuBundle:
    """The bundle of ``sets`` from their SSP files (``{set: path}``), checked on the client first."""
    check_available(settings)
    check_sets(sets)
    missing = [s for s in sets if s not in ssp_files]
    if missing:
        raise CosimError(f"no SSP file for set(s) {', '.join(missing)}")
    from cosim.master.ssp import read_system

    for s in sets:
        read_system(ssp_files[s])                      # a broken file fails here once, not on every point
    return FmuBundle.from_files({s: ssp_files[s] for s in sets})


class CosimEvaluator:
    """Runs points through the master with one cached :class:`~cosim.master.execution.Execution` per set."""

    def __init__(self, settings, bundle: FmuBundle | None):
        check_available(settings)
        if bundle is None:
            raise CosimError("--engine cosim: no FMUs were given to this worker")
        self.settings = settings
        self.algorithm = settings.algorithm or default_algorithm()
        self.paths = bundle.materialize()
        self._executions: dict = {}
        self._lock = threading.Lock()   # a Dask worker with several threads runs one point at a time here
        self.loads = 0          # how many times an SSP's FMUs were loaded (instances reused otherwise)
        self.runs = 0
        self.handles: dict[str, set] = {}   # set -> the distinct tuples of FMI instance handles its runs used

    def _execution(self, set_label: str):
        entry = self._executions.get(set_label)
        if entry is None:
            from cosim.master.execution import Execution
            from cosim.master.ssp import read_system

            path = self.paths.get(set_label)
            if path is None:
                raise CosimError(f"set '{set_label}' was not shipped to this worker (have: "
                                 f"{', '.join(self.paths)})")
            system = read_system(path)
            execution = Execution(system, observe=OBSERVED)
            nominal = {}
            for name, var in system.interfaces["plant"].variables.items():
                if var.causality == "parameter" and var.type == "Real" and var.start is not None:
                    nominal[name] = float(var.start)
            entry = (execution, nominal)
            self._executions[set_label] = entry
            self.loads += 1
        return entry

    def run(self, set_label: str, parameters: Mapping, scales: Mapping[str, float], stop: float, interrupt=None):
        with self._lock:
            return self._run(set_label, parameters, scales, stop, interrupt)

    def _run(self, set_label: str, parameters: Mapping, scales: Mapping[str, float], stop: float, interrupt):
        from cosim.master.algorithms import make_algorithm
        from cosim.master.observers import WallClockLimit
        from cosim.study.runner import run_recorded

        execution, nominal = self._execution(set_label)
        params = dict(parameters)
        for name, scale in scales.items():
            if float(scale) == 1.0:
                continue
            if name not in nominal:
                raise CosimError(f"the plant FMU has no Real parameter '{name}' to spread")
            params[f"plant.{name}"] = nominal[name] * float(scale)
        observers = []
        if self.settings.point_timeout is not None:
            observers.append(WallClockLimit(self.settings.point_timeout))
        try:   # the study's one case runner (cosim.study.runner.run_recorded)
            run = run_recorded(execution, make_algorithm(self.algorithm), OBSERVED, step=self.settings.step,
                               stop=stop, parameters=params, observers=observers, interrupt=interrupt)
        except BaseException:
            self._drop(set_label)
            raise
        self.runs += 1
        self.handles.setdefault(set_label, set()).add(
            tuple(sim.c.value for sim in execution.simulators.values()))
        return run.time, run.signals

    def stats(self) -> dict:
        """Loads, runs, and per set how many distinct instance-handle tuples served its runs (1 = reused)."""
        return {"loads": self.loads, "runs": self.runs, "paths": {k: str(v) for k, v in self.paths.items()},
                "instances": {k: len(v) for k, v in self.handles.items()}}

    def _drop(self, set_label: str) -> None:
        entry = self._executions.pop(set_label, None)
        if entry is not None:
            try:
                entry[0].close()
            except Exception:
                pass

    def close(self) -> None:
        for name in list(self._executions):
            self._drop(name)
