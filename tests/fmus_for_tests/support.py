"""Helpers for the master's tests: build the tiny test FMUs, write small SSP files, closed-form references."""
from __future__ import annotations

import shutil
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

HERE = Path(__file__).parent
LAG_SCRIPT = HERE / "cosim_test_lag.py"


def build_test_fmu(script: Path, dest: Path, **options) -> Path:
    """pythonfmu's build of a test FMU ``script`` into ``dest`` (``options``: FmuBuilder.build_FMU's), with the
    installed pythonfmu: a test process that already ran a Python FMU holds the copy bundled in that FMU, which has
    no binaries, and an FMU built with it has none either (fmus.builder.installed_pythonfmu)."""
    import importlib

    from fmus.builder import installed_pythonfmu

    dest.mkdir(parents=True, exist_ok=True)
    with installed_pythonfmu((Path(script).stem,)):
        return importlib.import_module("pythonfmu.builder").FmuBuilder.build_FMU(script, dest=dest, **options)


def build_lag_fmu(dest: Path) -> Path:
    """Build CosimTestLag.fmu (pythonfmu, with state handling) into ``dest``."""
    return build_test_fmu(LAG_SCRIPT, dest, needsExecutionTool="false", canGetAndSetFMUstate="true")


def _value(v) -> str:
    if isinstance(v, bool):
        return f'<ssv:Boolean value="{str(v).lower()}"/>'
    if isinstance(v, int):
        return f'<ssv:Integer value="{v}"/>'
    if isinstance(v, str):
        return f"<ssv:String value={quoteattr(v)}/>"
    return f'<ssv:Real value="{float(v)!r}"/>'


def ssd_text(components: dict[str, str], connections=(), parameters: dict[str, dict] | None = None,
             connectors: dict[str, list[tuple[str, str, str]]] | None = None, stop: float | None = None,
             step: float | None = None, step_hints: dict[str, float] | None = None, name: str = "test") -> str:
    """An SSP 1.0 SystemStructure.ssd: ``components`` {instance: source}, ``connections`` [(a, x, b, y)],
    ``parameters`` {instance: {variable: value}}, ``connectors`` {instance: [(name, kind, type)]}."""
    parameters = parameters or {}
    connectors = connectors or {}
    step_hints = step_hints or {}
    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
           'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
           'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
           'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" '
           f'version="1.0" name="{name}">',
           f'  <ssd:System name="{name}">', "    <ssd:Elements>"]
    for inst, source in components.items():
        out.append(f'      <ssd:Component name="{inst}" source="{source}" type="application/x-fmu-sharedlibrary">')
        if connectors.get(inst):
            out.append("        <ssd:Connectors>")
            for cname, kind, ctype in connectors[inst]:
                out.append(f'          <ssd:Connector name="{cname}" kind="{kind}"><ssc:{ctype}/></ssd:Connector>')
            out.append("        </ssd:Connectors>")
        if parameters.get(inst):
            out.append("        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>")
            out.append(f'          <ssv:ParameterSet version="1.0" name="{inst}-parameters"><ssv:Parameters>')
            for pname, value in parameters[inst].items():
                out.append(f'            <ssv:Parameter name="{pname}">{_value(value)}</ssv:Parameter>')
            out.append("          </ssv:Parameters></ssv:ParameterSet>")
            out.append("        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>")
        if inst in step_hints:
            out.append('        <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
                       f'<osp:StepSizeHint value="{step_hints[inst]!r}"/></ssc:Annotation></ssd:Annotations>')
        out.append("      </ssd:Component>")
    out.append("    </ssd:Elements>")
    if connections:
        out.append("    <ssd:Connections>")
        for a, x, b, y in connections:
            out.append(f'      <ssd:Connection startElement="{a}" startConnector="{x}" endElement="{b}" '
                       f'endConnector="{y}"/>')
        out.append("    </ssd:Connections>")
    out.append("  </ssd:System>")
    if stop is not None or step is not None:
        attrs = ' startTime="0.0"' + (f' stopTime="{stop!r}"' if stop is not None else "")
        out.append(f"  <ssd:DefaultExperiment{attrs}>")
        if step is not None:
            out.append('    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform"><osp:Algorithm>'
                       f'<osp:FixedStepAlgorithm baseStepSize="{step!r}"/></osp:Algorithm></ssc:Annotation>'
                       "</ssd:Annotations>")
        out.append("  </ssd:DefaultExperiment>")
    out.append("</ssd:SystemStructureDescription>")
    return "\n".join(out) + "\n"


def write_ssp(path: Path, ssd: str, fmus: dict[str, Path]) -> Path:
    """Write an .ssp archive holding ``SystemStructure.ssd`` and ``fmus`` {archive name: file}."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for arcname, f in fmus.items():
            zf.write(f, arcname)
    return path


def write_ssd_folder(folder: Path, ssd: str, fmus: dict[str, Path]) -> Path:
    """An unpacked SSP: ``folder/SystemStructure.ssd`` plus the FMUs at their archive names."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "SystemStructure.ssd").write_text(ssd)
    for arcname, f in fmus.items():
        (folder / arcname).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(f, folder / arcname)
    return folder


# ---- two lags in a loop: the closed-form continuous reference -------------------------------------------------
LOOP = dict(
    a=dict(T=0.5, K=1.0, D=0.4, x0=0.2, step_time=0.3, step_size=1.0, mode=0),
    b=dict(T=0.2, K=-2.0, D=-0.5, x0=0.0, mode=0),
)
"""Lag ``a`` (with a unit reference step at 0.3 s) and lag ``b`` in negative feedback, both with feed-through."""
LOOP_CONNECTIONS = [("a", "y", "b", "u"), ("b", "y", "a", "u")]


def loop_reference(times: np.ndarray, a=LOOP["a"], b=LOOP["b"]) -> dict[str, np.ndarray]:
    """Exact continuous-time a.y and b.y of the loop (u_a = y_b, u_b = y_a, r_a a step), by matrix exponential.

    y_a = x_a + Da (y_b + r), y_b = x_b + Db y_a  =>  y_a = (x_a + Da x_b + Da r) / (1 - Da Db).
    """
    Ta, Ka, Da = a["T"], a["K"], a["D"]
    Tb, Kb, Db = b["T"], b["K"], b["D"]
    s = 1.0 / (1.0 - Da * Db)
    # y_a = s*(xa + Da xb + Da r); y_b = xb + Db y_a
    Ya = np.array([s, s * Da])
    Yar = s * Da
    Yb = np.array([0.0, 1.0]) + Db * Ya
    Ybr = Db * Yar
    # xa' = (Ka (y_b + r) - xa)/Ta ; xb' = (Kb y_a - xb)/Tb
    A = np.array([Ka * Yb / Ta, Kb * Ya / Tb]) - np.diag([1 / Ta, 1 / Tb])
    B = np.array([Ka * (Ybr + 1.0) / Ta, Kb * Yar / Tb])
    x0 = np.array([a["x0"], b.get("x0", 0.0)])
    t_step = a["step_time"]
    r_size = a["step_size"]
    times = np.asarray(times, dtype=float)
    lam, V = np.linalg.eig(A)
    Vi = np.linalg.inv(V)

    def flow(tau, x_start):  # e^{A tau} x_start for every tau, by the eigen-decomposition of the 2x2 A
        return np.real((V[None] * np.exp(np.outer(tau, lam))[:, None, :]) @ (Vi @ x_start))

    x_inf = -np.linalg.solve(A, B * r_size)  # equilibrium after the step
    x_at_step = flow(np.array([t_step]), x0)[0]
    before = times < t_step
    x = np.empty((len(times), 2))
    r = np.where(before, 0.0, r_size)
    x[before] = flow(times[before], x0)
    x[~before] = x_inf + flow(times[~before] - t_step, x_at_step - x_inf)
    ya = x @ Ya + Yar * r
    yb = x @ Yb + Ybr * r
    return {"a.y": ya, "b.y": yb}


LAG_CONNECTORS = {i: [("u", "input", "Real"), ("y", "output", "Real")] for i in ("a", "b")}


def write_loop_ssp(path: Path, lag: Path) -> Path:
    """``path``: an .ssp archive of the two-lag loop :data:`LOOP` over the lag FMU ``lag`` (declared connectors,
    so libcosim reads it too), 2 s at 10 ms: the ``loop.ssp`` of docs/master.md's example."""
    ssd = ssd_text({"a": "lag.fmu", "b": "lag.fmu"}, LOOP_CONNECTIONS, parameters=LOOP, connectors=LAG_CONNECTORS,
                   stop=2.0, step=0.01)
    return write_ssp(path, ssd, {"lag.fmu": lag})


# ---- pytest fixtures (import them into a test module to use them); without pytest (python -m
# fmus_for_tests.loop, docs/master.md) the module is the helpers above and the fixtures plain functions --------------
try:
    import pytest  # noqa: E402
except ImportError:
    pytest = None


def _module_fixture(function):
    return function if pytest is None else pytest.fixture(scope="module")(function)


@_module_fixture
def lag_fmu(tmp_path_factory) -> Path:
    """CosimTestLag.fmu, built once per test module."""
    return build_lag_fmu(tmp_path_factory.mktemp("lag"))


@_module_fixture
def loop_ssp(lag_fmu, tmp_path_factory) -> Path:
    """An .ssp archive of the two-lag loop :data:`LOOP` (:func:`write_loop_ssp`)."""
    return write_loop_ssp(tmp_path_factory.mktemp("loop") / "loop.ssp", lag_fmu)
