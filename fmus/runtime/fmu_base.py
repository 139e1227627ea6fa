"""Common FMI face of the upfc-cosim slaves (bundled into every FMU; needs only pythonfmu's own files).

What it adds to :class:`pythonfmu.Fmi2Slave`:

* variables with units and honest dependencies, and a *complete* modelDescription: ``UnitDefinitions``,
  ``ModelStructure/Outputs`` with ``dependencies`` (direct feed-through) and ``InitialUnknowns`` (pythonfmu 0.7
  writes none, so its FMUs fail ``fmpy validate``);
* errors that never cross the FMI boundary: pythonfmu turns any Python exception into ``fmi2Fatal`` *and releases
  the Python instance*, after which further calls on it are unsafe. So a slave never raises: a rejected parameter
  or a failed step is logged with status Error and the reason, outputs read NaN, and every ``fmi2DoStep`` answers
  ``fmi2Discard`` (pythonfmu's status for ``do_step`` returning False) with ``fmi2Terminated`` set;
* ``fmi2GetFMUstate`` / ``fmi2SetFMUstate`` (and their serialisation) of the *whole* internal state: subclasses
  return every integrator state, the time and the inputs from :meth:`internal_state`, not only the registered
  variables (pythonfmu's default would silently drop an unregistered integrator state on rollback);
* one exception to "never raises": a module the slave needs (``REQUIRES``) that the host's Python lacks is raised
  from the constructor, so ``fmi2Instantiate`` returns NULL with the reason logged (status fmi2Fatal) instead of
  an instance that answers NaN; and the exit-time fault of pythonfmu's native library is defused first
  (:mod:`.native_host`).
"""
from __future__ import annotations

import ctypes
import math
import threading
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from .native_host import defuse_pythonfmu_exit_fault, require_modules

#: Unit definitions used by the slaves (FMI 2.0 BaseUnit exponents; "pu" is dimensionless per unit).
UNIT_DEFINITIONS = {
    "pu": {},
    "rad": {"rad": "1"},
    "deg": {"rad": "1", "factor": repr(math.pi / 180.0)},
    "s": {"s": "1"},
    "Hz": {"s": "-1"},
}

#: Events closer than this to a communication point (s) are treated as at that point.
EVENT_TOLERANCE = 1e-10

_NAN = float("nan")

_PINNED_GLOBALS: list = []


def pin_module_globals(namespace: dict) -> None:
    """Work around a reference-count bug of pythonfmu 0.7's loader: call at the end of every slave script.

    On every ``fmi2Instantiate`` pythonfmu imports the slave module, executes the script again in the module's
    globals and then ``Py_DECREF``s that dict although it holds only a *borrowed* reference. A script that defines
    no function of its own (ours subclass a bundled base) keeps no other reference to its globals, so the second
    instantiation in a process frees the module dict and crashes the host (segmentation fault). Each execution of
    the script calls this once, adding the one reference pythonfmu will take away.
    """
    _PINNED_GLOBALS.append(namespace)


_KEPT_THREAD_STATES: set[int] = set()


def keep_foreign_thread_state() -> bool:
    """Keep the Python thread state of a host thread that Python did not start alive across FMI calls; True when
    this call made it so.

    pythonfmu wraps every FMI call in ``PyGILState_Ensure``/``Release``. Called from a thread without a Python
    thread state (libcosim's worker threads, a C++ tool's threads), Ensure creates one and Release destroys it
    again, on every call. Measured with libcosim running the pi set (benchmarks/bench_master.py, same minute):
    40-71 µs per FMU per step with this, 139-148 µs without. One extra ``PyGILState_Ensure``, never released
    (nested: it only raises the thread's count), lets the state outlive each call, so later calls take the fast
    path. One state per host thread is kept until the interpreter finalizes. Python threads (FMPy in the main
    thread, Dask's workers) keep their own states already and are left alone.
    """
    ident = threading.get_ident()
    if ident in _KEPT_THREAD_STATES:
        return False
    _KEPT_THREAD_STATES.add(ident)
    if not isinstance(threading.current_thread(), threading._DummyThread):  # a thread Python started
        return False
    ctypes.pythonapi.PyGILState_Ensure()
    return True


class _UnitReal(Real):
    """A Real variable that writes its unit into the modelDescription."""

    def __init__(self, name: str, unit: str | None = None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


class UpfcSlave(Fmi2Slave):
    """Base of every upfc-cosim slave: declare variables with :meth:`parameter`, :meth:`input`, :meth:`output`.

    Subclasses implement :meth:`configure` (build the model from the parameters; raise on a bad parameter),
    :meth:`advance` (one communication step), :meth:`internal_state` / :meth:`restore_internal_state`.
    """

    author = "upfc-cosim"
    license = "MIT"
    #: Modules the slave needs beyond the standard library and pythonfmu, checked at instantiation.
    REQUIRES: tuple[str, ...] = ("numpy",)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defuse_pythonfmu_exit_fault(kwargs.get("resources"))  # first: it matters even if instantiation fails
        require_modules(type(self).__name__, self.REQUIRES)  # a missing one: fmi2Instantiate returns NULL
        self._failure: str | None = None
        self._configured = False
        self._frozen = False  # parameters are fixed once initialisation is over: no need to re-check them
        self._config_key = None
        self._output_deps: dict[str, tuple[str, ...]] = {}
        self._initial_deps: dict[str, tuple[str, ...] | None] = {}
        self._parameter_names: list[str] = []
        self._input_names: list[str] = []
        self.time = 0.0

    # ---- declarations -------------------------------------------------------------------------------------------
    def parameter(self, name: str, value, unit: str | None, description: str) -> None:
        """A fixed parameter (causality parameter, initial exact); Real when ``value`` is a float."""
        setattr(self, name, value)

        def setter(new_value, name=name):
            if self._frozen:  # FMI 2.0: a fixed parameter cannot change once initialisation is over
                self.log(f"{self.instance_name}: parameter {name} is fixed after initialisation; "
                         f"the new value {new_value!r} is ignored", Fmi2Status.warning)
            else:
                setattr(self, name, new_value)

        kw = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact,
                  description=description, setter=setter)
        if isinstance(value, bool):
            var = Boolean(name, **kw)
        elif isinstance(value, int):
            var = Integer(name, **kw)
        elif isinstance(value, str):
            var = String(name, **kw)
        else:
            var = _UnitReal(name, unit=unit, **kw)
        self.register_variable(var)
        self._parameter_names.append(name)

    def input(self, name: str, unit: str, description: str, start: float = 0.0) -> None:
        """A continuous Real input; setting it invalidates the output cache (outputs follow inputs at once)."""
        setattr(self, name, start)

        def setter(value, name=name):
            setattr(self, name, value)
            self.inputs_changed()

        self.register_variable(_UnitReal(name, unit=unit, causality=Fmi2Causality.input,
                                         variability=Fmi2Variability.continuous, description=description,
                                         setter=setter))
        self._input_names.append(name)

    def output(self, name: str, unit: str, description: str, getter, depends_on=(), initial_depends_on=None) -> None:
        """A continuous Real output computed when read. ``depends_on``: the inputs it depends on algebraically
        (its direct feed-through; empty when it is a function of the state only). ``initial_depends_on``: the
        knowns it depends on at initialisation (None: all of them)."""
        def safe_getter():
            if self._failure is not None:
                return _NAN
            try:
                return getter()
            except Exception as exc:  # never let an exception reach pythonfmu's C++ layer
                self.fail(f"cannot compute output {name}: {exc}")
                return _NAN

        self.register_variable(_UnitReal(name, unit=unit, causality=Fmi2Causality.output,
                                         variability=Fmi2Variability.continuous, initial=Fmi2Initial.calculated,
                                         description=description, getter=safe_getter))
        self._output_deps[name] = tuple(depends_on)
        self._initial_deps[name] = None if initial_depends_on is None else tuple(initial_depends_on)

    # ---- hooks for subclasses -----------------------------------------------------------------------------------
    def configure(self) -> None:
        """Build the model from the current parameter values; raise with a readable message if impossible."""

    def advance(self, t: float, h: float) -> None:
        """Advance the internal state from t to t + h with the inputs held."""
        raise NotImplementedError

    def internal_state(self) -> dict:
        """Every piece of internal state not held in registered variables (JSON-serialisable)."""
        return {}

    def restore_internal_state(self, state: dict) -> None:
        pass

    def inputs_changed(self) -> None:
        """Called whenever an input is set (invalidate output caches here)."""

    # ---- failure handling ---------------------------------------------------------------------------------------
    def fail(self, reason: str) -> None:
        """Put the instance in the failed state: logged with status Error, outputs NaN, doStep discards."""
        if self._failure is None:
            self._failure = reason
            self.log(f"{self.instance_name}: {reason}", Fmi2Status.error)

    def _parameter_values(self) -> tuple:
        return tuple(getattr(self, n) for n in self._parameter_names)

    def ensure_configured(self) -> bool:
        """(Re)build the model if the parameters changed since the last build; False if that failed."""
        if self._failure is not None:
            return False
        if self._frozen:
            return True
        key = self._parameter_values()
        if not self._configured or key != self._config_key:
            try:
                self.configure()
            except Exception as exc:
                self.fail(f"rejected parameters: {exc}")
                return False
            self._configured, self._config_key = True, key
        return True

    # ---- FMI calls ----------------------------------------------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            self.time = float(start_time)
        except Exception as exc:
            self.fail(f"setup_experiment: {exc}")

    def exit_initialization_mode(self):
        if self.ensure_configured():
            try:
                self.start(self.time)
            except Exception as exc:
                self.fail(f"initialisation failed: {exc}")
        self._frozen = self._configured

    def start(self, t0: float) -> None:
        """Called once at the end of initialisation (state to its initial value at t0)."""

    # ---- fast Real access (pythonfmu's generic get_real/set_real run an ABC isinstance per value) ----------------
    def _real_tables(self):
        getters, setters = {}, {}
        for vr, var in self.vars.items():
            if isinstance(var, Real):
                getters[vr] = var.getter
                if var.setter is not None:
                    setters[vr] = var.setter
        self._real_getters, self._real_setters = getters, setters
        return getters, setters

    def get_real(self, vrs):
        try:
            getters = self._real_getters
        except AttributeError:
            getters = self._real_tables()[0]
        try:
            return [float(getters[vr]()) for vr in vrs]
        except KeyError:
            return super().get_real(vrs)  # raises pythonfmu's own TypeError for a non-Real reference

    def set_real(self, vrs, values):
        try:
            setters = self._real_setters
        except AttributeError:
            setters = self._real_tables()[1]
        try:
            for vr, value in zip(vrs, values):
                setters[vr](value)
        except KeyError:
            super().set_real(vrs, values)

    def do_step(self, current_time, step_size):
        if threading.get_ident() not in _KEPT_THREAD_STATES:
            keep_foreign_thread_state()
        if self._failure is not None:
            self.log(f"{self.instance_name}: doStep refused, the instance failed earlier: {self._failure}",
                     Fmi2Status.error)
            return False
        if not 0.0 < step_size < math.inf:  # False for NaN too
            self.log(f"{self.instance_name}: doStep at t={current_time!r}: communication step {step_size!r} s "
                     "rejected, expected a finite positive number", Fmi2Status.error)
            return False
        if not -math.inf < current_time < math.inf:
            self.log(f"{self.instance_name}: doStep: current time {current_time!r} is not finite", Fmi2Status.error)
            return False
        try:
            self.advance(current_time, step_size)
        except Exception as exc:
            self.fail(f"doStep at t={current_time!r} s, h={step_size!r} s failed: {exc}")
            return False
        self.time = current_time + step_size
        return True

    # ---- FMU state ----------------------------------------------------------------------------------------------
    def _get_fmu_state(self):
        try:
            return {
                "parameters": {n: getattr(self, n) for n in self._parameter_names},
                "inputs": {n: getattr(self, n) for n in self._input_names},
                "time": self.time,
                "failure": self._failure,
                "configured": self._configured,
                "frozen": self._frozen,
                "internal": self.internal_state() if self._configured else None,
            }
        except Exception as exc:
            self.fail(f"get FMU state failed: {exc}")
            return {"failure": self._failure}

    def _set_fmu_state(self, state):
        try:
            if "parameters" not in state:
                raise ValueError("not an FMU state of this model")
            for name, value in state["parameters"].items():
                setattr(self, name, value)
            for name, value in state["inputs"].items():
                setattr(self, name, value)
            self.time = state["time"]
            self._failure = state["failure"]
            self._frozen = False
            if state["configured"] and self._failure is None:
                if self.ensure_configured():
                    self.restore_internal_state(state["internal"])
            self._frozen = state["frozen"] and self._configured
            self.inputs_changed()
        except Exception as exc:
            self.fail(f"set FMU state failed: {exc}")

    # ---- modelDescription ---------------------------------------------------------------------------------------
    def to_xml(self, model_options=dict()) -> Element:
        root = super().to_xml(model_options)
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        used = sorted({v.unit for v in self.vars.values() if isinstance(v, _UnitReal) and v.unit})
        if used:
            units = Element("UnitDefinitions")
            for name in used:
                unit = SubElement(units, "Unit", name=name)
                base = dict(UNIT_DEFINITIONS[name])
                if base:
                    SubElement(unit, "BaseUnit", base)
            pos = [i for i, child in enumerate(root) if child.tag == "CoSimulation"][0] + 1
            root.insert(pos, units)
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = SubElement(structure, "Outputs")
        initial = SubElement(structure, "InitialUnknowns")
        knowns = self._parameter_names + self._input_names
        for var in self.vars.values():
            if var.causality != Fmi2Causality.output:
                continue
            deps = " ".join(str(i) for i in sorted(index[n] for n in self._output_deps[var.name]))
            SubElement(outputs, "Unknown", index=str(index[var.name]), dependencies=deps)
            init_deps = self._initial_deps[var.name]
            attrs = {"index": str(index[var.name])}
            if init_deps is not None:
                attrs["dependencies"] = " ".join(str(i) for i in sorted(index[n] for n in init_deps if n in knowns))
            SubElement(initial, "Unknown", attrs)
        return root
