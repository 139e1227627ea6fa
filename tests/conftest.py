"""Shared fixtures: the FMUs built once per test session, and a thin FMI 2.0 driver over FMPy's FMU2Slave.

``built_fmus`` (session scope) builds every FMU, its cross-check data and the SSP files of every available set
(published, pi, and mu once its design file exists) into a temporary folder and returns that folder (a :class:`pathlib.Path`). Set ``UPFC_FMU_DIR`` to build
into (and reuse) a fixed folder across sessions; the builder skips what is up to date.

``open_fmu(name, instance=...)`` instantiates ``<built_fmus>/<name>.fmu`` with FMI logging on and returns an
:class:`FmuInstance`; every instance is freed at the end of the test.
"""
from __future__ import annotations

import os
import shutil
from ctypes import byref
from pathlib import Path

import pytest

# One BLAS thread per process: the suite runs one pytest-xdist worker per core and most tests start upfc-cosim
# processes beside it, so OpenBLAS's default of one thread per core per process oversubscribes the machine; its
# threads then spin-wait (a 166 x 333 SVD of the stability check took 2.7 s instead of 16 ms on a loaded 2-core
# machine). Set before NumPy loads in this process; the commands the tests start inherit it.
from cosim.cli import BLAS_THREAD_VARIABLES  # noqa: E402 - the command line's own list; it loads no NumPy

for _var in BLAS_THREAD_VARIABLES:
    os.environ.setdefault(_var, "1")


def _built_sets() -> tuple[str, ...]:
    from controllers.definitions import available_sets

    return available_sets()  # published, pi, and mu once controllers/designs/mu.json exists


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> Path:
    """Folder with every FMU, cross-check data and ``<set>.ssp`` of every available set (built once per session)."""
    from fmus.builder import build

    fixed = os.environ.get("UPFC_FMU_DIR")
    out = Path(fixed) if fixed else tmp_path_factory.mktemp("fmus")
    build(out, sets=_built_sets())
    return out


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory) -> Path:
    """The native kind's build folder (``fmus.builder.build(kind="native")``: C FMUs, cross-check data and every
    available set's SSP file), built once per session. The study's own tests run on it, as ``upfc-cosim`` does by
    default; the native kind equals the Python kind to 1e-9 pu in every closed loop (tests/test_native_closed_loop.py)."""
    from fmus.builder import build

    out = tmp_path_factory.mktemp("native_fmus")
    build(out, sets=_built_sets(), kind="native")
    return out


@pytest.fixture(scope="session")
def _extracted(built_fmus, tmp_path_factory):
    """FMU name -> (model description, unzip directory), extracted once per session."""
    from fmpy import extract, read_model_description

    cache = {}
    root = tmp_path_factory.mktemp("unzipped")

    def get(name):
        if name not in cache:
            path = built_fmus / f"{name}.fmu"
            cache[name] = (read_model_description(str(path)), extract(str(path), unzipdir=str(root / name)))
        return cache[name]

    yield get
    shutil.rmtree(root, ignore_errors=True)


class FmuInstance:
    """One FMI 2.0 co-simulation instance with name-based access and captured log messages."""

    def __init__(self, model_description, unzip_dir, instance_name):
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy.fmi1 import calloc, free

        self.md = model_description
        self.vars = {v.name: v for v in model_description.modelVariables}
        self.messages: list[tuple[int, str]] = []

        def logger(env, name, status, category, message):
            self.messages.append((status, message.decode(errors="replace") if message else ""))

        self._logger = fmi2CallbackLoggerTYPE(logger)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self.fmu = FMU2Slave(guid=model_description.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=model_description.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=callbacks, loggingOn=True)
        self.time = 0.0
        self._freed = False

    #: The FMPy method that sets / gets each variable type (FMI 2.0 names; an FMI 3.0 driver has its own).
    SETTERS = {"Real": "setReal", "Integer": "setInteger", "Boolean": "setBoolean", "String": "setString"}
    GETTERS = {"Real": "getReal", "Integer": "getInteger", "Boolean": "getBoolean"}

    def set(self, **values):
        for name, value in values.items():
            v = self.vars[name]
            getattr(self.fmu, self.SETTERS[v.type])([v.valueReference], [value])

    def get(self, *names):
        out = []
        for name in names:
            v = self.vars[name]
            out.append(getattr(self.fmu, self.GETTERS[v.type])([v.valueReference])[0])
        return out if len(out) != 1 else out[0]

    def initialize(self, start_time=0.0, **parameters):
        self.fmu.setupExperiment(startTime=start_time)
        self.set(**parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, h):
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def errors(self):
        return [m for s, m in self.messages if s >= 3]

    def free(self):
        if not self._freed:
            self._freed = True
            self.fmu.freeInstance()


def freed_after(open_one, tolerant: bool = False):
    """A factory fixture's body: yields ``factory(name, instance=None)``, which calls ``open_one`` the same way and
    keeps the instance; every instance is freed after the test (``tolerant``: an instance whose free fails, e.g.
    one a test left in an error state, does not fail the test)."""
    opened = []

    def factory(name, instance=None):
        inst = open_one(name, instance)
        opened.append(inst)
        return inst

    yield factory
    for inst in opened:
        try:
            inst.free()
        except Exception:
            if not tolerant:
                raise


@pytest.fixture
def open_fmu(_extracted):
    """Factory: ``open_fmu(name, instance="x")`` -> FmuInstance, freed after the test."""
    def open_one(name, instance):
        md, unzip = _extracted(name)
        return FmuInstance(md, unzip, instance or name)

    yield from freed_after(open_one, tolerant=True)
