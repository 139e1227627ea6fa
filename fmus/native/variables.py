"""The variables of each native FMU: the same names, types, units, descriptions, start values and value references
as the Python kind (``fmus/runtime``), read from the Python FMUs' own definitions rather than written twice. After them come the Model Exchange locals the
Python kind does not have (:func:`with_model_exchange`): each continuous state's derivative ``der(<state>)`` and, for a
controller, its states ``x[1]`` .. ``x[n]`` (the plant's states are its outputs delta, dw, Eqp, Efd, Vdc).

The plant's table is read from ``fmus/runtime/plant_slave.py`` (its ``PlantSlave.__init__`` declarations, in order,
with ``PARAMETER_DOCS``, ``INPUTS`` and the defaults of :class:`plant.params.PlantParams`); a controller's from the
``SPEC`` its generated Python slave carries (:func:`fmus.components.controller_component`). Value references count
from 0 in declaration order, as pythonfmu numbers them.
"""
from __future__ import annotations

import ast
import dataclasses
from dataclasses import dataclass
from pathlib import Path

PLANT_SLAVE = Path(__file__).resolve().parent.parent / "runtime" / "plant_slave.py"


@dataclass(frozen=True)
class Variable:
    """One scalar variable. ``depends``: the inputs an output depends on algebraically (feed-through), ``None`` for
    a non-output; ``initial_depends``: the knowns it depends on at initialisation (``None``: all of them)."""

    name: str
    type: str          # Real, Integer, Boolean, String
    causality: str     # parameter, input, output
    start: object
    unit: str | None
    description: str
    depends: tuple[str, ...] | None = None
    initial_depends: tuple[str, ...] | None = None
    state_depends: tuple[str, ...] = ()   # the continuous states an output depends on (Model Exchange)
    derivative: str | None = None         # a derivative's state (its name)

    @property
    def variability(self) -> str:
        return "fixed" if self.causality == "parameter" else "continuous"


@dataclass(frozen=True)
class ModelInfo:
    """What the modelDescription says about one FMU besides its variables."""

    name: str
    description: str
    stop_time: float
    variables: tuple[Variable, ...]
    states: tuple[str, ...] = ()          # the continuous states, in the model's order (Model Exchange)

    def index(self, name: str) -> int:
        """The value reference of variable ``name`` (its position in the table)."""
        return next(i for i, v in enumerate(self.variables) if v.name == name)


PLANT_STATES = ("delta", "dw", "Eqp", "Efd", "Vdc")
#: Unit of each plant state's derivative (rad/s for delta, pu/s for the others).
PLANT_DERIVATIVE_UNITS = {"delta": "rad/s"}
#: The plant states each output is computed from (the network solve uses delta, E'q and Vdc).
PLANT_OUTPUT_STATES = {"Pe2": ("delta", "Eqp", "Vdc"), "Pe": ("delta", "Eqp", "Vdc"), "Vt": ("delta", "Eqp", "Vdc"),
                       "dPe2": ("delta", "Eqp", "Vdc"), "Qe": ("delta", "Eqp", "Vdc"), "dVdc": ("Vdc",),
                       "Pm": ()}


def with_model_exchange(info: ModelInfo, local_states: tuple[str, ...], states: tuple[str, ...],
                        output_states: dict[str, tuple[str, ...]], derivative_unit) -> ModelInfo:
    """``info`` with Model Exchange's variables appended (value references after every existing one): the local
    states ``local_states`` (calculated: zero at initialisation) and ``der(s)`` for each state s of ``states``; each output's ``state_depends``
    from ``output_states`` (a state that is an output depends on itself)."""
    out = []
    for v in info.variables:
        if v.causality == "output":
            v = dataclasses.replace(v, state_depends=(v.name,) if v.name in states else output_states.get(v.name, ()))
        out.append(v)
    out += [Variable(n, "Real", "local", None, None, f"controller state {n} (Model Exchange)", initial_depends=())
            for n in local_states]
    out += [Variable(f"der({n})", "Real", "local", None, derivative_unit(n),
                     f"time derivative of the state {n} (Model Exchange)", derivative=n) for n in states]
    return dataclasses.replace(info, variables=tuple(out), states=states)


def _type_of(value) -> str:
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, str):
        return "String"
    return "Real"


def _module_literal(tree: ast.Module, name: str):
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise LookupError(f"{PLANT_SLAVE}: no module-level {name}")


def _value(node: ast.expr):
    """A declaration argument: a literal, or an expression over the loadings table (``LOADINGS["nominal"].P``)."""
    from plant.params import LOADINGS

    try:
        return ast.literal_eval(node)
    except ValueError:
        return eval(compile(ast.Expression(node), str(PLANT_SLAVE), "eval"), {"__builtins__": {}},  # noqa: S307
                    {"LOADINGS": LOADINGS})


def plant_model() -> ModelInfo:
    """The plant's variables, in the order (and so with the value references) of the Python plant FMU."""
    from plant.params import PlantParams

    tree = ast.parse(PLANT_SLAVE.read_text())
    docs = _module_literal(tree, "PARAMETER_DOCS")
    inputs = _module_literal(tree, "INPUTS")
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "PlantSlave")
    init = next(n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name == "__init__")
    input_names = tuple(name for name, _, _ in inputs)
    defaults = PlantParams()
    out: list[Variable] = []
    description, stop_time = "", 10.0
    for stmt in init.body:
        if isinstance(stmt, ast.Assign) and isinstance(stmt.targets[0], ast.Attribute) \
                and stmt.targets[0].attr == "description":
            description = ast.literal_eval(stmt.value)
        if isinstance(stmt, ast.For):
            loop_source = ast.unparse(stmt.iter)
            if "fields(PlantParams)" in loop_source:
                for f in dataclasses.fields(PlantParams):
                    unit, doc = docs[f.name]
                    value = getattr(defaults, f.name)
                    value = float(value) if isinstance(value, (int, float)) else value
                    out.append(Variable(f.name, _type_of(value), "parameter", value, unit, doc))
            elif loop_source == "INPUTS":
                out += [Variable(n, "Real", "input", 0.0, u, d) for n, u, d in inputs]
            continue
        if not (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Call)):
            continue
        call = stmt.value
        func = call.func
        kind = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else None
        if kind == "parameter":
            name, value, unit, doc = (_value(a) for a in call.args[:4])
            value = float(value) if _type_of(value) == "Real" else value
            out.append(Variable(name, _type_of(value), "parameter", value, unit, doc))
        elif kind == "out":
            name, unit, doc = (ast.literal_eval(a) for a in call.args[:3])
            deps = input_names if len(call.args) > 4 else ()
            out.append(Variable(name, "Real", "output", None, unit, doc, deps))
    for node in cls.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name) \
                and node.targets[0].id == "default_experiment":
            stop_time = float(next(k.value.value for k in node.value.keywords if k.arg == "stop_time"))
    info = ModelInfo("upfc_plant", description, stop_time, tuple(out))
    units = {v.name: v.unit for v in out}
    return with_model_exchange(info, (), PLANT_STATES, PLANT_OUTPUT_STATES,
                               lambda n: PLANT_DERIVATIVE_UNITS.get(n, f"{units[n]}/s"))


def controller_spec(name: str, ctrl, set_label: str) -> dict:
    """The SPEC dict of the Python controller FMU ``name`` (description, units, signs, matrices)."""
    from fmus.components import controller_component

    script = controller_component(name, ctrl, set_label).script
    tree = ast.parse(script)
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef))
    for node in cls.body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name) and node.targets[0].id == "SPEC":
            return ast.literal_eval(node.value)
    raise LookupError(f"{name}: the generated controller slave has no SPEC")


def controller_model(spec: dict) -> ModelInfo:
    """A controller's variables, as ``fmus/runtime/controller_slave.py`` declares them."""
    import numpy as np

    unit_in, unit_out = spec["input_unit"], spec["output_unit"]
    feedthrough = ("u",) if np.any(np.asarray(spec["D"], float) != 0.0) else ()
    refs = ("ref_step_time", "ref_step_size")
    variables = (
        Variable("ref_step_time", "Real", "parameter", float(spec.get("ref_step_time", 1.0)), "s",
                 "time of the reference step (s); r = 0 before it"),
        Variable("ref_step_size", "Real", "parameter", float(spec.get("ref_step_size", 0.0)), unit_in,
                 f"size of the reference step ({unit_in}): r = ref_step_size for t >= ref_step_time"),
        Variable("u", "Real", "input", 0.0, unit_in, f"local measurement deviation {spec['measurement']} ({unit_in})"),
        Variable("y", "Real", "output", None, unit_out,
                 f"actuator deviation to {spec['actuator']} ({unit_out}): y = K(s)(r - u); {spec['sign']}",
                 feedthrough, feedthrough + refs),
        Variable("r", "Real", "output", None, unit_in, f"reference r(t) ({unit_in})", (), refs),
        Variable("e", "Real", "output", None, unit_in, f"loop error r - u ({unit_in})", ("u",), ("u",) + refs),
    )
    n = np.atleast_2d(np.asarray(spec["A"], float)).shape[0] if np.asarray(spec["A"]).size else 0
    states = tuple(f"x[{i}]" for i in range(1, n + 1))
    info = ModelInfo(spec["model_name"], spec["description"], 5.0, variables)
    return with_model_exchange(info, states, states, {"y": states if np.any(np.asarray(spec["C"], float) != 0.0)
                                                      else ()}, lambda _: None)


def with_time(info: ModelInfo) -> ModelInfo:
    """``info`` with FMI 3.0's independent variable ``time`` (s) appended after every other variable."""
    time = Variable("time", "Real", "independent", None, "s", "simulation time (s)")
    return dataclasses.replace(info, variables=info.variables + (time,))
