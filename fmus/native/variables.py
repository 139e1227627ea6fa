"""The variables of each native FMU: the same names, types, units, descriptions, start values and value references
as the Python kind (``fmus/runtime``), read from the Python FMUs' own definitions rather than written twice.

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
    return ModelInfo("upfc_plant", description, stop_time, tuple(out))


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
    return ModelInfo(spec["model_name"], spec["description"], 5.0, variables)
