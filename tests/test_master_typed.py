"""The master on FMUs that are not the study's: FMI 2.0 and 3.0, every variable type, terminate and error requests.

The FMUs are the C test model ``tests/typed_fmus`` (built once per session with the system C compiler). Its
outputs after k steps at time t are closed forms of its parameters and inputs (src/typed_model.h), so a connected
component's outputs tell exactly what it received; unconnected, each FMU must equal FMPy's own ``simulate_fmu``.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.master import CosimError, Master
from cosim.master.execution import Execution
from cosim.master.master import default_record
from cosim.master.observers import Observer, read_csv
from cosim.master.ssp import read_system
from fmus_for_tests.support import ssd_text, write_ssp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent / "typed_fmus"))
import build as typed_build  # noqa: E402  (tests/typed_fmus/build.py)

pytestmark = pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler (cc)")

EPS = np.finfo(float).eps
TYPES = ("real", "int", "bool", "string", "enum")
STEP, STOP = 0.1, 1.0
PARAMS = {"p_real": 1.25, "p_int": 4, "p_bool": True, "p_string": "über", "p_enum": "green"}
INPUTS = {"u_real": -0.5, "u_int": 7, "u_bool": False, "u_string": "in", "u_enum": 3}
INPUTS3 = {**INPUTS, "u_f32": 0.375}
"""FMI 3.0's typed3 has a Float32 input too."""


@pytest.fixture(scope="session")
def typed(tmp_path_factory) -> Path:
    """typed2.fmu, typed3.fmu (co-simulation) and typed2me.fmu, typed3me.fmu (Model Exchange only)."""
    out = tmp_path_factory.mktemp("typed_fmus")
    for version in (2, 3):
        typed_build.build_fmu(out, version)
        typed_build.build_fmu(out, version, name=f"typed{version}me", interface="ModelExchange")
    typed_build.build_fmu(out, 3, name="typed3x", colors=OTHER_COLORS)
    return out


OTHER_COLORS = (("red", 1), ("green", 2), ("purple", 3))
"""typed3x.fmu's Enumeration: its third item differs from Color's blue = 3."""


def _write(typed, path, components, connections=(), parameters=None, enums=(), stop=STOP):
    """An SSP file; ``enums`` names (instance, variable) bound by Enumeration item name (ssv:Enumeration)."""
    ssd = ssd_text({k: f"{v}.fmu" for k, v in components.items()}, connections, parameters or {}, stop=stop,
                   step=STEP)
    for inst, var in enums:
        value = parameters[inst][var]
        ssd = ssd.replace(f'<ssv:Parameter name="{var}"><ssv:String value="{value}"/>',
                          f'<ssv:Parameter name="{var}"><ssv:Enumeration value="{value}"/>')
    fmus = {f"{f}.fmu": typed / f"{f}.fmu" for f in set(components.values())}
    return write_ssp(path, ssd, fmus)


def _cli(capsys, *argv):
    code = main(["run", *map(str, argv)])
    return code, capsys.readouterr().err.strip().splitlines()


def _item(name: str) -> int:
    return dict(typed_build.COLORS)[name]


def _model(k, t, p, u):
    """The model's outputs after k steps at t (src/typed_model.h), from parameters p and inputs u."""
    return {"y_real": p["p_real"] * t + u["u_real"], "y_int": p["p_int"] * k + u["u_int"],
            "y_bool": (k % 2 == 1) != (bool(p["p_bool"]) != bool(u["u_bool"])),
            "y_enum": 1 + (p["p_enum"] + u["u_enum"] + k) % 3, "y_string": f"{p['p_string']}/{k}/{u['u_string']}"}


# ---- one FMU alone: the master equals FMPy's simulate_fmu ---------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
def test_alone_equals_fmpy(typed, tmp_path, capsys, version):
    """Every type bound in the SSP (a String parameter, an Enumeration by item name, Booleans, Integers) and
    every input given a value: the recorded outputs equal FMPy's simulate_fmu of the same FMU with the same values
    (Integer, Boolean, Enumeration exactly; Real to the rounding of FMPy's accumulated time, bounded below)."""
    from fmpy import simulate_fmu

    inputs = INPUTS3 if version == 3 else INPUTS
    params = {"a": {**PARAMS, **inputs}}
    ssp = _write(typed, tmp_path / "alone.ssp", {"a": f"typed{version}"}, parameters=params, enums=[("a", "p_enum")])
    with Master(ssp) as master:
        series = master.run().series
    start = {**PARAMS, **inputs, "p_enum": _item(PARAMS["p_enum"])}
    ref = simulate_fmu(str(typed / f"typed{version}.fmu"), stop_time=STOP, output_interval=STEP,
                       start_values=start)
    assert len(ref) == len(series.time) == round(STOP / STEP) + 1
    assert np.max(np.abs(ref["time"] - series.time)) <= 11 * EPS * STOP
    for var in ("y_int", "y_bool", "y_enum") + (("y_f32",) if version == 3 else ()):
        assert np.array_equal(series[f"a.{var}"], ref[var].astype(float)), var
    # y_real = p_real * t + u_real: FMPy's t carries at most n roundings of its time sum (n <= 10 steps)
    bound = abs(PARAMS["p_real"]) * 11 * EPS * STOP + 2 * EPS * (abs(PARAMS["p_real"]) * STOP + 0.5)
    assert np.max(np.abs(series["a.y_real"] - ref["y_real"])) <= bound
    # and it is the model's closed form, every step (independent of FMPy)
    for k, t in enumerate(series.time):
        m = _model(k, t, start, start)
        assert series["a.y_int"][k] == m["y_int"] and series["a.y_bool"][k] == m["y_bool"]
        assert series["a.y_enum"][k] == m["y_enum"]
    # the command writes the same numbers; Strings are not in results.csv (docs/master.md)
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    assert code == 0, lines
    res = read_csv(tmp_path / "out" / "results.csv")
    assert "a.y_string" not in res.columns
    for c in series.columns:
        assert np.array_equal(res[c], series[c]), c


# ---- FMI 2.0 -> FMI 3.0 -> FMI 2.0, every type connected ----------------------------------------------------------
class _Strings(Observer):
    """The String outputs at every macro step (a TimeSeries holds numbers only)."""

    def __init__(self, names):
        self.variables, self.rows = tuple(names), []

    def start(self, execution, clock):
        self.ex = execution
        self.step_complete(0)

    def step_complete(self, n):
        self.rows.append([self.ex.value(v) for v in self.variables])


def _chain(typed, path):
    conns = [(a, f"y_{k}", b, f"u_{k}") for a, b in (("a", "b"), ("b", "c")) for k in TYPES]
    params = {"a": {**PARAMS, **INPUTS}, "b": {"p_real": -2.0, "p_int": -3, "p_string": "b", "u_f32": 0.375},
              "c": {"p_bool": True, "p_enum": 2, "p_string": ""}}
    return _write(typed, path, {"a": "typed2", "b": "typed3", "c": "typed2"}, conns, params,
                  enums=[("a", "p_enum")]), params


def test_mixed_versions_pass_every_type_through(typed, tmp_path, capsys):
    """a (FMI 2.0) -> b (FMI 3.0) -> c (FMI 2.0), Real/Integer/Boolean/String/Enumeration connected: under
    Gauss-Seidel (a, b, c) each FMU's outputs at t_n are its closed form of the outputs it was given at t_n, so
    b's and c's outputs show that every value arrived unchanged (Strings included, through b's own output)."""
    ssp, params = _chain(typed, tmp_path / "chain.ssp")
    system = read_system(ssp)
    strings = _Strings(["a.y_string", "b.y_string", "c.y_string"])
    with Execution(system, observe=default_record(system) + list(strings.variables)) as ex:
        from cosim.master.algorithms import make_algorithm
        from cosim.master.observers import TimeSeriesRecorder

        rec = TimeSeriesRecorder(default_record(system))
        ex.run(make_algorithm("gauss-seidel"), step=STEP, stop=STOP, observers=[rec, strings])
    s = rec.series()
    pa = {**PARAMS, "p_enum": _item(PARAMS["p_enum"])}
    defaults = {"p_real": 1.5, "p_int": 3, "p_bool": False, "p_string": "hello", "p_enum": 1}
    pb = {**defaults, "p_real": -2.0, "p_int": -3, "p_string": "b"}
    pc = {**defaults, "p_bool": True, "p_enum": 2, "p_string": ""}
    assert pa["p_enum"] == 2
    for k, t in enumerate(s.time):
        ya = {f"u_{x}": s[f"a.y_{x}"][k] for x in TYPES if x != "string"}
        ya["u_string"] = strings.rows[k][0]
        yb = {f"u_{x}": s[f"b.y_{x}"][k] for x in TYPES if x != "string"}
        yb["u_string"] = strings.rows[k][1]
        mb, mc = _model(k, t, pb, ya), _model(k, t, pc, yb)
        assert strings.rows[k][1] == mb["y_string"] and strings.rows[k][2] == mc["y_string"]
        for x in ("int", "bool", "enum"):
            assert s[f"b.y_{x}"][k] == mb[f"y_{x}"] and s[f"c.y_{x}"][k] == mc[f"y_{x}"], (k, x)
        # Real: one multiply-add in C, the same in Python: equal to the rounding of each
        for name, m in (("b", mb), ("c", mc)):
            assert abs(s[f"{name}.y_real"][k] - m["y_real"]) <= 2 * EPS * (abs(m["y_real"]) + 2.0)
        assert s["b.y_f32"][k] == 2 * 0.375   # FMI 3.0 Float32: input given in the SSP, output 2 u_f32
    assert strings.rows[-1][2] == "/10/b/10/über/10/in"
    # the command runs the same file to the same numbers
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    assert code == 0, lines
    res = read_csv(tmp_path / "out" / "results.csv")
    for c in s.columns:
        assert np.array_equal(res[c], s[c]), c


# ---- a component asks to terminate; a component fails -------------------------------------------------------------
def _subprocess(*argv, cwd):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "cosim.cli", "run", *map(str, argv)], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("who", ["a", "b"])   # a: FMI 2.0 (discard + fmi2Terminated), b: FMI 3.0 (terminateSimulation)
def test_terminate_request_ends_the_run_cleanly(typed, tmp_path, who):
    """terminate_time = 0.3 s: the run ends at 0.3 s with exit 0, the record up to there, one line naming the
    component; the Python API says who and when in attributes."""
    ssp, params = _chain(typed, tmp_path / "chain.ssp")
    params[who]["terminate_time"] = 0.3
    ssp = _write(typed, tmp_path / "term.ssp", {"a": "typed2", "b": "typed3", "c": "typed2"},
                 [(a, f"y_{k}", b, f"u_{k}") for a, b in (("a", "b"), ("b", "c")) for k in TYPES], params,
                 enums=[("a", "p_enum")])
    with Master(ssp) as master:
        result = master.run()
        ended = master.execution.terminated
    assert (ended.component, ended.time) == (who, 0.3) and result.terminated == str(ended)
    assert result.series.time[-1] == 0.3 and len(result.series.time) == 4
    proc = _subprocess("--ssp", ssp, "--out", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    said = [line for line in proc.stderr.splitlines() if f"component '{who}'" in line]
    assert len(said) == 1, proc.stderr
    res = read_csv(tmp_path / "out" / "results.csv")
    assert res.time[-1] == 0.3 and np.array_equal(res["a.y_int"], result.series["a.y_int"])


@pytest.mark.parametrize("who, function", [("a", "fmi2DoStep"), ("b", "fmi3DoStep")])
def test_error_stays_an_error(typed, tmp_path, who, function):
    """error_time = 0.3 s: the step from 0.3 s fails; exit 2, one error line, the record up to 0.3 s."""
    ssp, params = _chain(typed, tmp_path / "chain.ssp")
    params[who]["error_time"] = 0.3
    ssp = _write(typed, tmp_path / "err.ssp", {"a": "typed2", "b": "typed3", "c": "typed2"},
                 [(a, f"y_{k}", b, f"u_{k}") for a, b in (("a", "b"), ("b", "c")) for k in TYPES], params,
                 enums=[("a", "p_enum")])
    with Master(ssp) as master, pytest.raises(CosimError) as info:
        master.run()
    e = info.value
    assert (e.component, e.fmi_function, e.status, e.time) == (who, function, "error", 0.3)
    assert e.partial.series.time[-1] == 0.3
    proc = _subprocess("--ssp", ssp, "--out", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1].startswith("upfc-cosim run: error: ")
    assert read_csv(tmp_path / "out" / "results.csv").time[-1] == 0.3


# ---- bad input: one line, exit 2, before any step -----------------------------------------------------------------
def _bad(typed, tmp_path, name, components, connections=(), parameters=None, enums=()):
    return _write(typed, tmp_path / f"{name}.ssp", components, connections, parameters or {}, enums=enums)


BAD = {   # name: (components, connections, parameters, enums), (component, variable) the error names
    "fmi2-real-to-fmi3-int32": (({"a": "typed2", "b": "typed3"}, [("a", "y_real", "b", "u_int")], None, ()),
                                ("b", "u_int")),
    "string-to-real": (({"a": "typed3", "b": "typed2"}, [("a", "y_string", "b", "u_real")], None, ()),
                       ("b", "u_real")),
    "enum-integer-outside": (({"a": "typed2"}, (), {"a": {"p_enum": 7}}, ()), ("a", "p_enum")),
    "enum-name-outside": (({"a": "typed3"}, (), {"a": {"p_enum": "purple"}}, [("a", "p_enum")]), ("a", "p_enum")),
    "fmi3-without-cosimulation": (({"a": "typed3me"}, (), None, ()), ("a", None)),
    "model-exchange-only": (({"a": "typed2me"}, (), None, ()), ("a", None)),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_input_is_one_line_before_any_step(typed, tmp_path, capsys, name):
    (components, connections, parameters, enums), (component, variable) = BAD[name]
    connected = {(b, y) for _, _, b, y in connections}
    given = {k: {var: v for var, v in (INPUTS3 if f.startswith("typed3") else INPUTS).items()
                 if (k, var) not in connected} for k, f in components.items()}
    for k, extra in (parameters or {}).items():
        given[k].update(extra)
    ssp = _bad(typed, tmp_path, name, components, connections, given, enums)
    with pytest.raises(CosimError) as info:
        read_system(ssp)
    e = info.value
    assert (e.file, e.component) == (str(ssp), component) and e.time is None
    if variable is not None:
        assert e.variable == variable
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    assert code == 2 and len(lines) == 1 and lines[0].startswith("upfc-cosim run: error: "), lines
    assert not (tmp_path / "out").exists()   # refused before any step: nothing written


def test_enumeration_override_by_name_or_value(typed, tmp_path):
    """``parameters={"a.p_enum": "blue"}`` gives the item's value (y_enum follows it); a name or value outside
    the items is refused before the run, naming the variable."""
    params = {"a": {**PARAMS, **INPUTS3}}
    ssp = _write(typed, tmp_path / "e.ssp", {"a": "typed3"}, parameters=params, enums=[("a", "p_enum")])
    with Master(ssp) as master:
        for value in ("blue", 3):
            s = master.run(parameters={"a.p_enum": value}).series
            assert s["a.y_enum"][4] == _model(4, 0.4, {**PARAMS, "p_enum": 3}, INPUTS3)["y_enum"]
        for bad in ("purple", 4):
            with pytest.raises(CosimError) as info:
                master.run(parameters={"a.p_enum": bad})
            assert (info.value.component, info.value.variable, info.value.time) == ("a", "p_enum", None)


def test_iterative_rolls_back_fmi2_and_fmi3_alike(typed, tmp_path):
    """The iterative algorithm saves and restores every FMU's state (fmi2GetFMUstate, fmi3GetFMUState) around
    each repeated step. On the open chain a -> b -> c it must find what Gauss-Seidel gets without iterating: the
    Real outputs of t_(n+1) feeding the inputs of t_(n+1); the Real outputs agree to its tolerance (1e-10
    relative). A restore that failed to rewind b (FMI 3.0) would count its steps twice: y_int = p_int * k shows k."""
    ssp, _ = _chain(typed, tmp_path / "chain.ssp")
    with Master(ssp) as master:
        gs = master.run(algorithm="gauss-seidel").series
        it = master.run(algorithm="iterative").series
    for c in ("a.y_real", "b.y_real", "c.y_real"):
        assert np.max(np.abs(it[c] - gs[c]) / (1 + np.abs(gs[c]))) <= 1e-10, c
    assert np.array_equal(it["a.y_int"], gs["a.y_int"])   # a has no inputs connected
    # b.y_int = -3 k + (the y_int of a it was given): k counted once per step, whatever the rollbacks. Which
    # value of a it was given depends on the step's evaluations: discrete values are not iterated, each
    # evaluation passes them after every FMU stepped (t_n's after one evaluation, t_(n+1)'s after more)
    k = np.arange(1, len(it.time))
    given = it["b.y_int"][1:] + 3 * k
    assert np.all((given == it["a.y_int"][1:]) | (given == it["a.y_int"][:-1])), given


# ---- review of issue 15: what a fresh tester broke ----------------------------------------------------------------
def test_string_in_record_is_the_error_alone(typed, tmp_path):
    """A String named in ``record=`` is refused (a record holds numbers) by the CosimError alone, with an empty
    partial record (the recorder never started), not an AttributeError chained to it."""
    params = {"a": {**PARAMS, **INPUTS}}
    ssp = _write(typed, tmp_path / "s.ssp", {"a": "typed2"}, parameters=params, enums=[("a", "p_enum")])
    with Master(ssp, record=["a.y_real", "a.y_string"]) as master, pytest.raises(CosimError) as info:
        master.run()
    e = info.value
    assert type(e) is CosimError and e.__context__ is None
    assert (e.file, e.component, e.variable, e.time) == (str(ssp), "a", "y_string", None)
    assert len(e.partial.series.time) == 0 and not e.partial.complete


def test_recording_fmi3s_independent_variable_is_refused_before_the_run(typed, tmp_path):
    """FMI 3.0's ``time`` (causality independent) cannot be read through fmi3GetFloat64: refused in one line when
    the record is laid out, not an fmi3GetFloat64 error at t = 0 s."""
    params = {"a": {**PARAMS, **INPUTS3}}
    ssp = _write(typed, tmp_path / "s.ssp", {"a": "typed3"}, parameters=params, enums=[("a", "p_enum")])
    with pytest.raises(CosimError) as info:
        with Master(ssp, record=["a.y_real", "a.time"]) as master:
            master.run()
    e = info.value
    assert (e.file, e.component, e.variable, e.time) == (str(ssp), "a", "time", None)


@pytest.mark.parametrize("fmu, variable, value", [("typed2", "u_int", 3_000_000_000), ("typed3", "p_int", -2**31 - 1),
                                                  ("typed2", "p_int", 2**31)])
def test_integer_outside_its_type_is_refused(typed, tmp_path, capsys, fmu, variable, value):
    """An Integer binding outside the variable's type (FMI 2.0 Integer and FMI 3.0 Int32: 32-bit) is refused before
    any step, not wrapped by the C call; the same value as an override too; the type's bounds pass."""
    inputs = INPUTS3 if fmu == "typed3" else INPUTS
    params = {"a": {**PARAMS, **inputs, variable: value}}
    ssp = _write(typed, tmp_path / "big.ssp", {"a": fmu}, parameters=params, enums=[("a", "p_enum")])
    with pytest.raises(CosimError) as info:
        read_system(ssp)
    assert (info.value.file, info.value.component, info.value.variable) == (str(ssp), "a", variable)
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    assert code == 2 and len(lines) == 1 and lines[0].startswith("upfc-cosim run: error: "), lines
    assert not (tmp_path / "out").exists()
    ok = _write(typed, tmp_path / "ok.ssp", {"a": fmu}, parameters={"a": {**PARAMS, **inputs}},
                enums=[("a", "p_enum")])
    with Master(ok) as master:
        with pytest.raises(CosimError) as info:
            master.run(parameters={f"a.{variable}": value})
        assert (info.value.component, info.value.variable, info.value.time) == ("a", variable, None)
        for bound in (-2**31, 2**31 - 1):
            assert master.system.check_settable("a", variable, bound, "override") == bound


def test_integer_ranges_are_the_c_types():
    """Each FMI integer type's range is its C type's (numpy's iinfo of the same width and signedness)."""
    from cosim.master.structure import integer_range

    for name in ("Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"):
        info = np.iinfo(name.lower())
        assert integer_range(name) == (int(info.min), int(info.max)), name
    assert integer_range("Integer") == integer_range("Int32")   # FMI 2.0's fmi2Integer is an int


def test_enumeration_items_mismatch_names_the_items(typed, tmp_path):
    """Connected Enumerations whose items differ: the message names the differing items."""
    ssp = _write(typed, tmp_path / "items.ssp", {"a": "typed2", "b": "typed3x"}, [("a", "y_enum", "b", "u_enum")],
                 {"a": {**PARAMS, **INPUTS}, "b": {k: v for k, v in INPUTS3.items() if k != "u_enum"}},
                 enums=[("a", "p_enum")])
    with pytest.raises(CosimError) as info:
        read_system(ssp)
    assert (info.value.component, info.value.variable) == ("b", "u_enum")
    assert "blue=3" in str(info.value) and "purple=3" in str(info.value)


def test_enumeration_outside_value_and_name_said_alike(typed, tmp_path):
    """An Integer outside the items and a name outside them: the same message but for the value."""
    said = {}
    for bad in (7, "purple"):
        params = {"a": {**PARAMS, **INPUTS3, "p_enum": bad}}
        ssp = _write(typed, tmp_path / f"e{bad}.ssp", {"a": "typed3"}, parameters=params,
                     enums=[("a", "p_enum")] if isinstance(bad, str) else ())
        with pytest.raises(CosimError) as info:
            read_system(ssp)
        assert (info.value.component, info.value.variable) == ("a", "p_enum")
        said[bad] = str(info.value).removeprefix(f"{ssp}: ").replace(repr(bad), "X")
    assert said[7] == said["purple"]


def test_fmu_named_by_its_file_name(typed, tmp_path):
    """A Model-Exchange-only FMU's refusal names it as every other message does (its file name)."""
    ssp = _write(typed, tmp_path / "me.ssp", {"a": "typed3me"})
    with pytest.raises(CosimError) as info:
        read_system(ssp)
    assert "(typed3me.fmu)" in str(info.value) and "resources/" not in str(info.value)


# ---- connector units (SSP 1.0: a connector's unit is the unit of the value there) ---------------------------------
UNITS_XML = {"mm": '<ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>',
             "s": '<ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit>',
             "cm+2": '<ssc:Unit name="cm+2"><ssc:BaseUnit m="1" factor="0.01" offset="2"/></ssc:Unit>',
             "degF": '<ssc:Unit name="degF"><ssc:BaseUnit K="1" factor="0.5555555555555556" '
                     'offset="255.3722222222222"/></ssc:Unit>'}


def _unit_ssp(typed, path, units: dict):
    """a (typed2).y_real -> b (typed3).u_real, the connectors given ``units`` {(instance, connector): unit}; every
    unit of UNITS_XML defined in ssd:Units. typed's y_real is declared in m (UnitDefinitions: m), u_real has none."""
    params = {"a": {**PARAMS, **INPUTS}, "b": {**PARAMS, **{k: v for k, v in INPUTS3.items() if k != "u_real"}}}
    connectors = {}
    for (inst, name), unit in units.items():
        kind = "output" if name.startswith("y_") else "input"
        connectors.setdefault(inst, []).append((name, kind, f'Real unit="{unit}"'))
    ssd = ssd_text({"a": "typed2.fmu", "b": "typed3.fmu"}, [("a", "y_real", "b", "u_real")], params,
                   connectors=connectors, stop=STOP, step=STEP)
    for inst in ("a", "b"):
        ssd = ssd.replace(f'<ssv:Parameter name="p_enum"><ssv:String value="{PARAMS["p_enum"]}"/>',
                          f'<ssv:Parameter name="p_enum"><ssv:Enumeration value="{PARAMS["p_enum"]}"/>')
    ssd = ssd.replace("  </ssd:System>", f"  </ssd:System><ssd:Units>{''.join(UNITS_XML.values())}</ssd:Units>")
    return write_ssp(path, ssd, {f: typed / f for f in ("typed2.fmu", "typed3.fmu")})


@pytest.mark.parametrize("units, where", [
    ({("a", "y_real"): "ft"}, ("a", "y_real")),          # not defined anywhere: cannot be related to m
    ({("a", "y_real"): "s"}, ("a", "y_real")),           # defined, another base unit than the FMU's m
    ({("b", "u_real"): "s"}, ("b", "u_real")),           # the connection m -> s
    ({("a", "y_real"): "mm", ("b", "u_real"): "degF"}, ("b", "u_real")),   # mm -> degF
])
def test_unit_contradiction_is_refused(typed, tmp_path, capsys, units, where):
    ssp = _unit_ssp(typed, tmp_path / "u.ssp", units)
    with pytest.raises(CosimError) as info:
        read_system(ssp)
    assert (info.value.file, info.value.component, info.value.variable) == (str(ssp), *where)
    code, lines = _cli(capsys, "--ssp", ssp, "--out", tmp_path / "out")
    assert code == 2 and len(lines) == 1 and lines[0].startswith("upfc-cosim run: error: "), lines
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("units, factor", [
    ({}, 1.0),
    ({("a", "y_real"): "mm"}, 1000.0),                   # a's value in mm at its connector; b's has no unit
    ({("a", "y_real"): "m", ("b", "u_real"): "mm"}, 1000.0),   # b's u_real (no unit of its own) takes mm
    ({("a", "y_real"): "mm", ("b", "u_real"): "mm"}, 1000.0),
    ({("b", "u_real"): "cm+2"}, (100.0, -200.0)),      # m -> cm+2 (SI = 0.01 x + 2): x = 100 m - 200
])
def test_connector_units_are_converted(typed, tmp_path, units, factor):
    """b.u_real receives a.y_real converted to the unit at b's connector: b.y_real = p_real t + factor a.y_real
    + offset, to the rounding of the composed factor and offset (a few eps) and of the sum."""
    factor, offset = factor if isinstance(factor, tuple) else (factor, 0.0)
    ssp = _unit_ssp(typed, tmp_path / "u.ssp", units)
    (conn,) = read_system(ssp).connections
    assert abs(conn.factor - factor) <= 4 * EPS * factor and abs(conn.offset - offset) <= 4 * EPS * abs(offset)
    with Master(ssp, record=["a.y_real", "b.y_real"]) as master:
        s = master.run().series
    expected = PARAMS["p_real"] * s.time + factor * s["a.y_real"] + offset
    bound = 8 * EPS * (np.abs(PARAMS["p_real"] * s.time) + factor * np.abs(s["a.y_real"]) + abs(offset) + 1)
    # b's output at step k reads a's output of the same step (Gauss-Seidel, a before b)
    assert np.all(np.abs(s["b.y_real"][1:] - expected[1:]) <= bound[1:])
