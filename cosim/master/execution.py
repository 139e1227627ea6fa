"""The execution: owns one FMU instance per component (FMPy ``FMU2Slave`` or ``FMU3Slave``), the signal bus and
the clock.

Each component is instantiated once per :class:`Execution` and reused across runs through ``fmi2Reset`` (or, if
an FMU refuses to reset, freed and instantiated again). Life-cycle calls go through FMPy's slave classes; the
per-step calls (``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal``) go straight to the FMU's C entry points with
value references resolved once and every value kept in one preallocated :mod:`array` (the *bus*), whose memory
the FMU reads and writes directly: no Python list is built on the hot path.

Bus layout: per simulator, a contiguous block of the outputs the master reads (connected or observed) followed
by a contiguous block of its connected inputs; a connection is a copy ``bus[input] = factor*bus[output]+offset``.
Real values live in ``bus`` (``array('d')``); Integer, Boolean and Enumeration values in ``ibus`` (``array('i')``);
Strings in ``sbus`` (a list of ``str``). FMI 3.0 and the types that are not the bus's own C type go through
:mod:`cosim.master.calls`. A component's request to terminate ends a run cleanly (:attr:`Execution.terminated`).

How a macro step is taken is the algorithm's business (:mod:`cosim.master.algorithms`); what is recorded is the
observers' (:mod:`cosim.master.observers`); values injected before the start are parameter overrides
(``run(parameters=...)``). All times are in seconds.
"""
from __future__ import annotations

import array
import ctypes
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from cosim.master.calls import BUS_OF, FMI2_TERMINATED, FMI3_ON_BUS, Fmi3Step, function_name, group_call, rebound
from cosim.master.errors import CosimError, Interrupted, Terminated
from cosim.master.interrupts import Interrupt
from cosim.master.structure import System, coerce_value

STATUS = ("OK", "warning", "discard", "error", "fatal", "pending")
_FMI3_RENAMED = {"SetReal": "SetFloat64", "GetReal": "GetFloat64", "GetFMUstate": "GetFMUState",
                 "SetFMUstate": "SetFMUState", "FreeFMUstate": "FreeFMUState"}
_ERROR = 1  # statuses above fmi2Warning are failures



def _unzip(fmu_path: Path) -> Path:
    """The FMU's extracted folder, from the bounded cache keyed by the archive's content (:mod:`cosim.master.cache`:
    extracted once, reused by later processes, never evicted while a live process uses it).

    The folder is never deleted while the process runs: removing the files of a loaded pythonfmu FMU at exit
    made the interpreter abort in its exit handlers about one run in ten here ('corrupted double-linked list').
    """
    from cosim.master import cache

    try:
        return cache.entry("fmus", fmu_path, _extract_fmu)
    except Exception as exc:
        raise CosimError(f"{fmu_path}: cannot extract FMU: {' '.join(str(exc).split())}") from None


def _extract_fmu(fmu_path: Path, folder: Path) -> None:
    from fmpy import extract

    extract(str(fmu_path), str(folder))


class _LogSink:
    """Keeps the last messages an FMU instance logged (to quote them in errors)."""

    def __init__(self):
        self.messages: list[tuple[int, str]] = []

    def add(self, status: int, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        self.messages.append((int(status), " ".join(text.split())))
        del self.messages[:-20]

    def last_problem(self) -> str | None:
        for status, text in reversed(self.messages):
            if status >= 1 and text:
                return text
        return None


_SINKS: dict[int, _LogSink] = {}
_LOGGER = None


def _logger():
    """One FMI logger callback for the whole process, alive until exit, dispatching on componentEnvironment.

    It takes the message as written and does not use FMPy's variadic-formatting proxy, which keeps a single
    process-wide target (the last one registered) and would route every FMU's messages to one instance's sink.
    """
    global _LOGGER
    if _LOGGER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def dispatch(env, instance, status, category, message):
            sink = _SINKS.get(env or 0)
            if sink is not None:
                sink.add(status, message)

        _LOGGER = fmi2CallbackLoggerTYPE(dispatch)
    return _LOGGER


class Simulator:
    """One FMU instance (a slot): FMPy ``FMU2Slave`` / ``FMU3Slave`` for the life cycle plus raw entry points for
    the hot path (FMI 3.0's ``fmi3DoStep`` behind FMI 2.0's call shape, :class:`~cosim.master.calls.Fmi3Step`).

    Attributes set by :class:`Execution` for the algorithms: ``set_inputs()`` and ``get_outputs()`` (no-argument
    callables returning the FMI status), ``do_step(c, t, h, flag)`` with ``c = self.c``, ``pushes`` (the bus
    copies this simulator's outputs feed), ``inputs`` / ``outputs`` (bus index ranges).
    """

    def __init__(self, name: str, system: System, before_instantiate=None, terminations: list | None = None):
        from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackAllocateMemoryTYPE, \
            fmi2CallbackFreeMemoryTYPE
        from fmpy.fmi3 import FMU3Slave
        from fmpy import calloc, free

        self.name = name
        self.system = system
        self.before_instantiate = before_instantiate
        self.interface = system.interfaces[name]
        self.fmi3 = self.interface.fmi_version.startswith("3.")
        self.fmu_path = self.interface.path
        self.label = f"component '{name}' ({self.fmu_path.name})"
        unzip_dir = _unzip(self.fmu_path)
        try:
            self.fmu = (FMU3Slave if self.fmi3 else FMU2Slave)(
                guid=self.interface.guid, unzipDirectory=str(unzip_dir),
                modelIdentifier=self.interface.model_identifier, instanceName=name)
        except Exception as exc:
            raise CosimError(f"{system.file}: {self.label}: cannot load the FMU: {' '.join(str(exc).split())}") \
                from None
        self.log = _LogSink()
        key = id(self.log)
        _SINKS[key] = self.log
        self._sink_key = key
        if self.fmi3:  # FMPy passes no instanceEnvironment: a callback of this instance's own (kept by the FMU3Slave)
            self._callbacks = None
            self._log3 = lambda env, status, category, message: self.log.add(status, message)
        else:
            callbacks = fmi2CallbackFunctions()
            callbacks.logger = _logger()
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            callbacks.componentEnvironment = key
            self._callbacks = callbacks
        # Fresh function objects without argtypes: ctypes then passes our preallocated objects unconverted.
        lib = ctypes.CDLL(self.fmu.dll._name, handle=self.fmu.dll._handle)  # same library, fresh function objects
        self._lib = lib
        self._fn = {}
        v = "fmi3" if self.fmi3 else "fmi2"
        state = ("GetFMUState", "SetFMUState", "FreeFMUState") if self.fmi3 else \
            ("GetFMUstate", "SetFMUstate", "FreeFMUstate")
        for role, fn in zip(("get_state", "set_state", "free_state", "do_step"), (*state, "DoStep")):
            self._fn[role] = getattr(lib, v + fn, None)
        if self.fmi3:
            self.do_step = Fmi3Step(self, self._fn["do_step"], terminations if terminations is not None else [])
        else:
            self.do_step = self._fn["do_step"]
        self.c: ctypes.c_void_p | None = None
        self._experiment = (0.0, None)
        self.state = "new"  # new, instantiated, initialized, running, terminated, failed, fatal
        self._instantiate()

    # ---- life cycle -------------------------------------------------------------------------------------------
    def _instantiate(self) -> None:
        if self.before_instantiate is not None:
            self.before_instantiate(self.interface, Path(self.fmu.unzipDirectory))
        try:
            if self.fmi3:
                self.fmu.instantiate(loggingOn=True, logMessage=self._log3)
            else:
                self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        except Exception as exc:
            raise self._error(self.fmi("fmi2Instantiate"), detail=str(exc)) from None
        self.c = ctypes.c_void_p(self.fmu.component)
        self.state = "instantiated"

    def prepare(self) -> None:
        """Bring the instance back to the instantiated state: reset it if it has run, else leave it."""
        if self.state == "instantiated":
            return
        if self.state == "fatal":
            raise CosimError(f"{self.system.file}: {self.label}: cannot be reset: the FMU reported a fatal error "
                             f"earlier; start a new execution", file=self.system.file, component=self.name,
                             fmi_function="fmi2Reset", status="fatal")
        try:
            if self.before_instantiate is not None:  # some FMUs instantiate anew inside fmi2Reset (pythonfmu)
                self.before_instantiate(self.interface, Path(self.fmu.unzipDirectory))
            self.fmu.reset()
            self.state = "instantiated"
            self.log.messages.clear()
            return
        except Exception:
            pass
        try:  # the FMU does not reset: start over with a new instance
            self.fmu.freeInstance()
        except Exception:
            pass
        self._instantiate()

    def setup(self, start: float, stop: float) -> None:
        if self.fmi3:  # FMI 3.0 takes the experiment in fmi3EnterInitializationMode
            self._experiment = (start, stop)
            return
        self._checked("fmi2SetupExperiment", lambda: self.fmu.setupExperiment(startTime=start, stopTime=stop))

    def enter_initialization(self) -> None:
        if self.fmi3:
            start, stop = self._experiment
            self._checked("fmi3EnterInitializationMode",
                          lambda: self.fmu.enterInitializationMode(startTime=start, stopTime=stop))
            return
        self._checked("fmi2EnterInitializationMode", self.fmu.enterInitializationMode)

    def exit_initialization(self) -> None:
        self._checked(self.fmi("fmi2ExitInitializationMode"), self.fmu.exitInitializationMode)
        self.state = "running"

    def terminate(self) -> None:
        if self.state == "running":
            self._checked(self.fmi("fmi2Terminate"), self.fmu.terminate)
            self.state = "terminated"

    def fmi(self, name: str) -> str:
        """An FMI 2.0 function's name as this FMU's version spells it (``fmi2DoStep`` -> ``fmi3DoStep``)."""
        if not self.fmi3:
            return name
        return "fmi3" + _FMI3_RENAMED.get(name[4:], name[4:])

    def function(self, kind: str, fmi_type: str):
        """The raw entry point ``fmi<v><kind><type>`` (``kind``: Set or Get), without argtypes."""
        name = function_name(self.interface.fmi_version, kind, fmi_type)
        try:
            return getattr(self._lib, name)
        except AttributeError:
            raise CosimError(f"{self.system.file}: {self.label}: the FMU does not export {name}",
                             file=self.system.file, component=self.name, fmi_function=name) from None

    def free(self) -> None:
        if self.state in ("new", "fatal"):
            return
        try:
            if self.state == "running":
                self.fmu.terminate()
        except Exception:
            pass
        try:
            self.fmu.freeInstance()
        except Exception:
            pass
        self.state = "new"
        _SINKS.pop(self._sink_key, None)

    def _checked(self, function: str, call) -> None:
        try:
            call()
        except Exception as exc:
            self.state = "failed"
            raise self._error(function, detail=str(exc)) from None

    # ---- typed values (slow path: parameters, start values, single reads) ------------------------------------
    def set_value(self, variable: str, value, where: str) -> None:
        """Give ``variable`` a value (typed by the model description)."""
        v = self.system.variable(self.name, variable)
        value = coerce_value(value, v.type, where)
        name = function_name(self.interface.fmi_version, "Set", v.declared)
        try:  # FMPy's setters take Python values (a String as str: it encodes it itself)
            getattr(self.fmu, "s" + name[5:])([v.value_reference], [value])
        except Exception as exc:
            self.state = "failed"
            raise self._error(name, variable=variable, detail=str(exc)) from None

    def get_value(self, variable: str):
        v = self.system.variable(self.name, variable)
        name = function_name(self.interface.fmi_version, "Get", v.declared)
        try:
            value = getattr(self.fmu, "g" + name[5:])([v.value_reference])[0]
        except Exception as exc:
            raise self._error(name, variable=variable, detail=str(exc)) from None
        return value.decode("utf-8", "replace") if isinstance(value, bytes) else value

    # ---- state (rollback) ------------------------------------------------------------------------------------
    def get_state(self) -> ctypes.c_void_p:
        state = ctypes.c_void_p()
        status = self._fn["get_state"](self.c, ctypes.byref(state))
        if status > _ERROR:
            raise self._error(self.fmi("fmi2GetFMUstate"), status)
        return state

    def set_state(self, state: ctypes.c_void_p) -> None:
        status = self._fn["set_state"](self.c, state)
        if status > _ERROR:
            raise self._error(self.fmi("fmi2SetFMUstate"), status)

    def free_state(self, state: ctypes.c_void_p) -> None:
        if state:
            self._fn["free_state"](self.c, ctypes.byref(state))

    # ---- messages --------------------------------------------------------------------------------------------
    def _message(self, function: str, status: int | None = None, t: float | None = None,
                 variable: str | None = None, detail: str | None = None) -> str:
        parts = [f"{self.system.file}: {self.label}"]
        if variable:
            parts[0] += f", variable '{variable}'"
        what = f"{function} failed"
        if status is not None:
            what += f" with status {STATUS[status] if 0 <= status < len(STATUS) else status}"
        if t is not None:
            what += f" at t = {t:.6g} s"
        parts.append(what)
        reason = self.log.last_problem() or (" ".join(detail.split()) if detail else None)
        if reason and not reason.startswith(f"{function} failed"):   # FMPy's own text says only what `what` says
            parts.append(reason)
        return ": ".join(parts)

    def _error(self, function: str, status: int | None = None, t: float | None = None,
               variable: str | None = None, detail: str | None = None) -> CosimError:
        """The CosimError of a failed FMI call, its facts also as attributes."""
        name = None if status is None else (STATUS[status] if 0 <= status < len(STATUS) else str(status))
        return CosimError(self._message(function, status, t, variable, detail), file=self.system.file,
                          component=self.name, variable=variable, fmi_function=function, status=name, time=t)

    def failure(self, function: str, status: int, t: float, variable: str | None = None) -> CosimError:
        """The CosimError for a failed hot-path call (and remember the instance needs a reset or more); an FMI 2.0
        ``fmi2DoStep`` discard with ``fmi2Terminated`` true is the FMU's request to stop: :class:`Terminated`."""
        if function == "fmi2DoStep" and status == 2 and not self.fmi3 and self._terminated():
            return Terminated(f"{self.system.file}: {self.label} asked to end the simulation at t = {t:.6g} s "
                              f"(fmi2DoStep returned discard, fmi2Terminated is true); the run ends there",
                              file=self.system.file, component=self.name, fmi_function=function, status="discard",
                              time=t)
        self.state = "fatal" if status == 4 else "failed"
        return self._error(self.fmi(function), status, t, variable)

    def _terminated(self) -> bool:
        """fmi2GetBooleanStatus(fmi2Terminated), False where the FMU does not answer it, or where its last logged
        message is an error: pythonfmu reports every failed ``do_step`` (one that returned False) as discard with
        fmi2Terminated true, and such FMUs log their reason at status error first (the study's slaves do)."""
        if self.log.messages and self.log.messages[-1][0] >= 3:
            return False
        fn = getattr(self._lib, "fmi2GetBooleanStatus", None)
        value = ctypes.c_int(0)
        return fn is not None and fn(self.c, FMI2_TERMINATED, ctypes.byref(value)) <= _ERROR and bool(value.value)


MAX_TIME = (2 ** 63 - 1) / 1e9
"""The largest time (s) a :class:`Clock` takes: int64 nanoseconds, about 292 years."""


class Clock:
    """Communication points t_n = (start_ns + n * step_ns) / 1e9 s, counted in integer nanoseconds.

    Times are exact decimals (no accumulated rounding; the same doubles libcosim passes its FMUs). The step must
    be a whole number of nanoseconds, every time at most :data:`MAX_TIME` in magnitude, and the run length a
    whole number of steps.
    """

    def __init__(self, start: float, step: float, stop: float, where: str):
        self.start_ns = _nanoseconds(start, "start time", where)
        self.step_ns = _nanoseconds(step, "step", where)
        self.stop_ns = _nanoseconds(stop, "stop time", where)
        if self.step_ns <= 0:
            raise CosimError(f"{where}: the step must be positive, got {step!r} s", file=where)
        if self.stop_ns <= self.start_ns:
            raise CosimError(f"{where}: the stop time {stop:g} s must be after the start time {start:g} s", file=where)
        length = self.stop_ns - self.start_ns
        if length % self.step_ns:
            raise CosimError(f"{where}: the stop time {stop:g} s is not a whole number of steps of {step:g} s "
                             f"after the start time {start:g} s ({length / self.step_ns:.6g} steps)", file=where)
        self.steps = length // self.step_ns
        self.start, self.step, self.stop = self(0), self.step_ns / 1e9, stop

    def __call__(self, n: int) -> float:
        return (self.start_ns + n * self.step_ns) / 1e9


def _nanoseconds(value: float, what: str, where: str) -> int:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise CosimError(f"{where}: the {what} must be a number, got {value!r}", file=where) from None
    if not math.isfinite(value):
        raise CosimError(f"{where}: the {what} must be finite, got {value!r}", file=where)
    if abs(value) > MAX_TIME:
        raise CosimError(f"{where}: the {what} {value:g} s is out of range; expected at most {MAX_TIME:.4g} s "
                         "(the clock counts int64 nanoseconds, as FMI hosts such as libcosim do)", file=where)
    ns = round(value * 1e9)
    if abs(ns / 1e9 - value) > 1e-12 * max(1.0, abs(value)):
        raise CosimError(f"{where}: the {what} {value!r} s is not a whole number of nanoseconds", file=where)
    return ns


@dataclass(frozen=True)
class Slot:
    """Where one variable's current value lives: ``bus`` is ``"real"``, ``"int"`` (Integer, Boolean, Enumeration)
    or ``"str"`` (String), ``index`` into it."""

    component: str
    variable: str
    type: str
    bus: str
    index: int
    causality: str


class Execution:
    """The simulators of one :class:`~cosim.master.structure.System`, their bus, and the run loop.

    ``observe`` names extra variables (``"instance.variable"``, outputs or locals) the bus must carry for
    observers; connected inputs and outputs are always on it. ``before_instantiate(interface, unzip_dir)``, if
    given, is called before every ``fmi2Instantiate`` and ``fmi2Reset`` (an opt-in compatibility hook, such as
    :func:`cosim.master.compat.pythonfmu07.donate_module_reference`; the master itself reaches FMUs only
    through FMI). One Execution can :meth:`run` many times; each run
    resets the instances instead of loading the FMUs again.

    ``interrupt`` (:class:`cosim.master.interrupts.Interrupt`, the process's Ctrl-C / SIGTERM request) is checked after
    every macro step; the FMI calls run with the signal deferred, so a stop request is raised as
    :class:`~cosim.master.errors.Interrupted` at a step boundary, never inside an FMU. An FMU call that fails while a stop
    is requested (a KeyboardInterrupt pythonfmu caught and returned as an error status) is reported as the
    interrupt, not as an FMU failure.
    """

    def __init__(self, system: System, observe: Iterable[str] = (), before_instantiate=None,
                 interrupt: Interrupt | None = None):
        self.system = system
        self.interrupt = interrupt if interrupt is not None else Interrupt(raises=False)  # never requested
        self._requests: list = []  # FMI 3.0 terminateSimulation requests of the current step
        self.terminated: Terminated | None = None  # the last run's end on a component's request, or None
        self.simulators: dict[str, Simulator] = {}
        try:
            with self.interrupt.deferred():
                try:
                    for name in system.component_names:
                        self.simulators[name] = Simulator(name, system, before_instantiate, self._requests)
                except CosimError:
                    self.interrupt.check()
                    raise
                self.interrupt.check()
        except BaseException:
            self.close()
            raise
        self._layout(tuple(observe))
        self.time = 0.0
        self.step_count = 0

    # ---- bus -------------------------------------------------------------------------------------------------
    def _layout(self, observe: Sequence[str]) -> None:
        system = self.system
        wanted_outputs: dict[str, list[str]] = {n: [] for n in self.simulators}
        inputs: dict[str, list[str]] = {n: [] for n in self.simulators}
        for conn in system.connections:
            if conn.start_connector not in wanted_outputs[conn.start_element]:
                wanted_outputs[conn.start_element].append(conn.start_connector)
            inputs[conn.end_element].append(conn.end_connector)
        for q in observe:
            comp, v = system.resolve(q)
            if v.causality == "independent":   # FMI 3.0's time variable: the FMI calls do not read it
                raise CosimError(f"{system.file}: {q} is the FMU's independent variable (time), which the FMU does "
                                 f"not let be read; every record has the time column", file=system.file,
                                 component=comp, variable=v.name)
            if v.causality == "input":
                if v.name not in inputs[comp]:  # an unconnected input: read it back as an output-like value
                    wanted_outputs[comp].append(v.name)
            elif v.name not in wanted_outputs[comp]:
                wanted_outputs[comp].append(v.name)

        self.slots: dict[str, Slot] = {}
        sizes = {"real": 0, "int": 0, "str": 0}
        layout = {}
        for name, sim in self.simulators.items():
            groups = {}
            for role, names in (("out", wanted_outputs[name]), ("in", inputs[name])):
                variables = [system.variable(name, n) for n in names]
                # one group per FMI type, each contiguous on its bus: sorted by type
                for v in sorted(variables, key=lambda v: (BUS_OF.get(v.type, ""), v.declared)):
                    kind = BUS_OF.get(v.type)
                    if kind is None or (sim.fmi3 and v.declared not in FMI3_ON_BUS):
                        raise CosimError(f"{system.file}: {name}.{v.name}: variables of type {v.declared} cannot "
                                         f"be connected or observed", file=system.file, component=name,
                                         variable=v.name)
                    index = sizes[kind]
                    sizes[kind] += 1
                    self.slots[f"{name}.{v.name}"] = Slot(name, v.name, v.type, kind, index, v.causality)
                    groups.setdefault((role, v.declared, kind), []).append((v.value_reference, index))
            layout[name] = groups
        self.bus = array.array("d", [0.0]) * max(sizes["real"], 1)
        self.ibus = array.array("i", [0]) * max(sizes["int"], 1)
        self.sbus = [""] * sizes["str"]
        buses = {"real": self.bus, "int": self.ibus, "str": self.sbus}

        for name, sim in self.simulators.items():
            setters, getters = [], []
            real_out, real_in = [], []
            for (role, fmi_type, kind), entries in layout[name].items():
                indices = [i for _, i in entries]
                assert indices == list(range(indices[0], indices[0] + len(indices)))  # contiguous by construction
                vrs = (ctypes.c_uint * len(entries))(*[vr for vr, _ in entries])
                (setters if role == "in" else getters).append(group_call(sim, role, fmi_type, vrs, indices,
                                                                         buses[kind]))
                if kind == "real":
                    (real_in if role == "in" else real_out).extend(indices)
            sim.outputs = range(min(real_out), max(real_out) + 1) if real_out else range(0)
            sim.inputs = range(min(real_in), max(real_in) + 1) if real_in else range(0)
            sim.setters, sim.getters = setters, getters
            sim.set_inputs = _combine(setters)
            sim.get_outputs = _combine(getters)

        # a zero-copy view of each simulator's Real outputs: sum(view) is NaN or infinite iff one of them is
        whole = memoryview(self.bus)
        for sim in self.simulators.values():
            sim.output_view = whole[sim.outputs.start:sim.outputs.stop]

        # connections become bus copies, grouped by the simulator whose outputs feed them
        for sim in self.simulators.values():
            sim.pushes, sim.int_pushes, sim.scaled_pushes, sim.str_pushes = [], [], [], []
        self.consumers: dict[str, set[str]] = {n: set() for n in self.simulators}
        for conn in system.connections:
            src = self.slots[f"{conn.start_element}.{conn.start_connector}"]
            dst = self.slots[f"{conn.end_element}.{conn.end_connector}"]
            sim = self.simulators[conn.start_element]
            self.consumers[conn.start_element].add(conn.end_element)
            if src.bus == "int":
                sim.int_pushes.append((dst.index, src.index))
            elif src.bus == "str":
                sim.str_pushes.append((dst.index, src.index))
            elif (conn.factor, conn.offset) == (1.0, 0.0):
                sim.pushes.append((dst.index, src.index))
            else:
                sim.scaled_pushes.append((dst.index, src.index, conn.factor, conn.offset))
        for sim in self.simulators.values():
            sim.pushes = tuple(sim.pushes)
            sim.plain = not (sim.int_pushes or sim.scaled_pushes or sim.str_pushes)  # all plain Real copies

    def _rebind(self, sim: Simulator) -> None:
        """Re-create the hot-path partials after a simulator got a new instance handle."""
        for group in (sim.setters, sim.getters):
            for k, call in enumerate(group):
                group[k] = rebound(call, sim.c)
        sim.set_inputs = _combine(sim.setters)
        sim.get_outputs = _combine(sim.getters)

    def slot(self, qualified: str) -> Slot:
        """Where ``"instance.variable"`` lives on the bus (it must be connected or observed)."""
        try:
            return self.slots[qualified]
        except KeyError:
            comp, v = self.system.resolve(qualified)  # raises for unknown names
            raise CosimError(f"{self.system.file}: {qualified} is not on the bus; observe it when creating the "
                             f"execution", file=self.system.file, component=comp, variable=v.name) from None

    def value(self, qualified: str):
        """The current bus value of ``"instance.variable"``."""
        s = self.slot(qualified)
        value = {"real": self.bus, "int": self.ibus, "str": self.sbus}[s.bus][s.index]
        return bool(value) if s.type == "Boolean" else value

    def push(self, sim: Simulator) -> None:
        """Copy ``sim``'s outputs into the inputs they are connected to (on the bus only)."""
        bus = self.bus
        for d, s in sim.pushes:
            bus[d] = bus[s]
        for d, s, f, o in sim.scaled_pushes:
            bus[d] = f * bus[s] + o
        ibus = self.ibus
        for d, s in sim.int_pushes:
            ibus[d] = ibus[s]
        sbus = self.sbus
        for d, s in sim.str_pushes:
            sbus[d] = sbus[s]

    def check_finite(self, sim: Simulator, t: float) -> None:
        """Raise a CosimError naming the variable if ``sim``'s outputs on the bus are not all finite."""
        total = sum(sim.output_view)
        if total - total == 0.0:  # NaN or an infinity makes this NaN; a sum that overflowed is checked below
            return
        bus = self.bus
        for i in sim.outputs:
            if not math.isfinite(bus[i]):
                name = next(s.variable for s in self.slots.values() if s.bus == "real" and s.index == i)
                sim.state = "failed"
                raise CosimError(f"{self.system.file}: {sim.label}, variable '{name}': the FMU returned "
                                 f"{bus[i]!r} at t = {t:.6g} s", file=self.system.file, component=sim.name,
                                 variable=name, time=t)

    # ---- run ---------------------------------------------------------------------------------------------------
    def initialize(self, start: float, stop: float, parameters: Mapping[str, object] | None = None) -> None:
        """Reset (or keep) every instance, set up the experiment, apply the SSP's values then ``parameters``
        (``{"instance.variable": value}``, overrides on top of the SSP), and leave initialization mode."""
        overrides: dict[str, dict[str, object]] = {n: {} for n in self.simulators}
        for qualified, value in (parameters or {}).items():
            comp, v = self.system.resolve(qualified)
            overrides[comp][v.name] = self.system.check_settable(comp, v.name, value, "override")
        for name, sim in self.simulators.items():
            old = sim.c
            sim.prepare()
            if sim.c is not old:
                self._rebind(sim)
            sim.setup(start, stop)
        for name, sim in self.simulators.items():
            values = dict(self.system.start_values.get(name, {}))
            values.update(overrides[name])
            for var, value in values.items():
                sim.set_value(var, value, f"{self.system.file}: {name}.{var}")
            # unconnected inputs the SSP gives a value to are set above; connected inputs start from the bus
            sim.enter_initialization()
        for sim in self.simulators.values():
            sim.exit_initialization()
        self.time = start
        self.step_count = 0

    def read_all(self, t: float) -> None:
        """Fetch every simulator's outputs (after initialization) and check them."""
        for sim in self.simulators.values():
            status = sim.get_outputs()
            if status > _ERROR:
                raise sim.failure("fmi2GetReal", status, t)
            self.check_finite(sim, t)

    def rates(self, clock: Clock, steps: Mapping[str, float] | None = None) -> dict[str, int]:
        """Each component's communication step as a multiple of the base step: from ``steps`` (s, by component),
        else the SSP's step-size hint, else 1. Every multiple must be a whole number that divides the run."""
        rates = {}
        where = str(self.system.file)
        steps = dict(steps or {})
        unknown = set(steps) - set(self.simulators)
        if unknown:
            raise CosimError(f"{where}: communication steps given for unknown components {sorted(unknown)}",
                             file=where, component=sorted(unknown)[0])
        for name in self.simulators:
            h = steps.get(name, self.system.component(name).step_size)
            if h is None:
                rates[name] = 1
                continue
            try:
                h_ns = _nanoseconds(h, f"communication step of '{name}'", where)
            except CosimError as exc:
                raise exc.fill(component=name)
            if h_ns <= 0 or h_ns % clock.step_ns:
                raise CosimError(f"{where}: the communication step {h:g} s of '{name}' is not a whole multiple of "
                                 f"the base step {clock.step:g} s", file=where, component=name)
            m = h_ns // clock.step_ns
            if clock.steps % m:
                raise CosimError(f"{where}: the communication step {h:g} s of '{name}' does not divide the run "
                                 f"from {clock.start:g} s to {clock.stop:g} s", file=where, component=name)
            rates[name] = m
        return rates

    def run(self, algorithm, *, step: float, stop: float, start: float = 0.0,
            steps: Mapping[str, float] | None = None, parameters: Mapping[str, object] | None = None,
            observers: Sequence = (), interrupt: Interrupt | None = None) -> Clock:
        """Initialize every instance and step ``algorithm`` from ``start`` to ``stop`` (s) with base ``step``.

        ``steps`` gives components their own communication step (s, a multiple of ``step``); ``parameters``
        overrides values on top of the SSP (``{"instance.variable": value}``). Observers are told about every
        step and are finished also when the run fails; the failure is then raised as a one-line CosimError.
        ``interrupt`` replaces the execution's own for this run. A stop request ends the run after the current
        macro step with :class:`~cosim.master.errors.Interrupted` (its ``time`` the last complete step, s); observers are
        finished with it as the error. Returns the run's :class:`Clock`.
        """
        clock = Clock(start, step, stop, str(self.system.file))
        rates = self.rates(clock, steps)
        self.clock = clock
        flag = interrupt if interrupt is not None else self.interrupt
        with flag.deferred():
            try:
                self.initialize(clock.start, clock.stop, parameters)
            except CosimError:
                flag.check(clock.start)
                raise
            flag.check(clock.start)
            # bound after initialize(): a simulator whose fmi2Reset failed has a new instance handle now
            algorithm.bind(self, clock, rates)
            self._steps(algorithm, clock, observers, flag)
        return clock

    def _steps(self, algorithm, clock: Clock, observers: Sequence, flag: Interrupt) -> None:
        error: BaseException | None = None
        n = 0
        started = []
        requests = self._requests
        requests.clear()
        self.terminated = None
        try:
            algorithm.initialize()
            for obs in observers:
                obs.start(self, clock)
                started.append(obs)
            notify = [obs.step_complete for obs in observers]
            step_fn = algorithm.step
            for n in range(clock.steps):
                step_fn(n)
                if requests:  # an FMI 3.0 component asked to end the simulation in this step
                    end = self._requested_end(clock, n)
                    if end > n:
                        for f in notify:
                            f(end)
                    n = end
                    break
                for f in notify:
                    f(n + 1)
                if flag.signum is not None:  # a stop request: end here, between FMI calls
                    n += 1
                    raise Interrupted(clock(n), flag.signum)
            else:
                n = clock.steps
        except Terminated as exc:  # FMI 2.0: the step from t_n was refused, t_n is the last complete point
            if flag.signum is not None:
                error = Interrupted(clock(n), flag.signum)
                raise error from None
            self.terminated = exc
        except CosimError as exc:
            if flag.signum is None:
                error = exc
                raise
            error = Interrupted(clock(n), flag.signum)  # the failure is the interrupt, caught inside an FMU
            raise error from None
        except BaseException as exc:
            error = exc
            raise
        finally:
            self.step_count = n
            self.time = clock(n)
            for obs in started:
                obs.finish(n, error)
            if error is None:
                self.terminate()

    def _requested_end(self, clock: Clock, n: int) -> int:
        """The step count the run ends at after FMI 3.0 ``terminateSimulation`` requests in the step from t_n:
        n + 1 if every requester completed the step, else n; sets :attr:`terminated`."""
        sim, reached, complete = self._requests[0]
        end = n + 1 if all(done for _, _, done in self._requests) else n
        self.terminated = Terminated(
            f"{self.system.file}: {sim.label} asked to end the simulation at t = {reached:.6g} s (fmi3DoStep set "
            f"terminateSimulation); the run ends at t = {clock(end):.6g} s", file=self.system.file,
            component=sim.name, fmi_function="fmi3DoStep", time=clock(end))
        self._requests.clear()
        return end

    def terminate(self) -> None:
        for sim in self.simulators.values():
            if sim.state == "running":
                sim.terminate()

    def close(self) -> None:
        """Free every instance (the Execution cannot run afterwards)."""
        with self.interrupt.deferred():
            for sim in self.simulators.values():
                sim.free()
        self.simulators = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _combine(calls):
    """One no-argument callable for several FMI get/set calls (the single-call case costs nothing extra)."""
    if not calls:
        return _ok
    if len(calls) == 1:
        return calls[0]

    def call_all():
        status = 0
        for call in calls:
            s = call()
            if s > status:
                status = s
        return status

    return call_all


def _ok():
    return 0
