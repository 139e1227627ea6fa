"""The study's scenarios as plain data: what is disturbed, when, at which loadings, and the FMU parameters that do it.

Three scenarios reproduce the paper's time-domain figures (Taher et al. 2008, section "Simulation results"):

``pe2-step``  0.1 pu step in the line-2 power reference Pe2_ref (Figs. 13-15: nominal, heavy, very heavy loading).
``pm-step``   0.1 pu step in the mechanical power Pm (Fig. 16 (a)-(c): the same three loadings).
``fault``     three-phase fault at the generator terminals (Vt = 0) on the nonlinear plant (Fig. 17):
              10 ms and 15 ms at nominal loading, 12 ms at heavy loading ("operating point 2"; the appendix lists
              three loadings, so operating points 1, 2, 3 are nominal, heavy, very heavy).

Timing (chosen here, the paper prints none): every disturbance happens at ``EVENT_TIME`` = 1.0 s, so each record
begins with one second at the operating point (a drift there exposes a wrong initialisation), and every run stops
at 16.0 s, i.e. 15 s after the disturbance, the window of Figs. 13-15 and 16 (c). Figs. 16 (a, b) and 17 (a, b)
show 10 s and Fig. 17 (c) 5 s; the fault runs keep 15 s so that recovery (|dw| < 1e-4 pu) can be checked 10 s
after clearing. The paper's plotted windows and axis ranges are kept per case in :attr:`Case.paper` for comparison.

Plant model: the fault exists only on the nonlinear plant. The abstract speaks of "nonlinear time simulation", so
the steps default to the nonlinear plant as well; the linear plant is allowed for them (0.1 pu is small enough for
the linear model to be a meaningful comparison).

Everything a run needs is set through FMU parameters (docs/contracts.md), so an SSP file replays it alone;
:meth:`Case.fmu_parameters` gives them, every scenario parameter explicitly (zeros included), keyed
``<instance>.<variable>``. Nothing here imports FMI or the plant.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

from cosim.master.errors import CosimError
from fmus import wiring

EVENT_TIME = wiring.EVENT_TIME
"""Time of every scenario's disturbance (s); defined in fmus/wiring.py, which the SSP writer reads too."""

STOP_TIME = wiring.STOP_TIME
"""Default stop time (s): 15 s after the disturbance, the paper's window (fmus/wiring.py)."""

STEP_SIZE = 0.1
"""Size of the Pe2-reference and Pm steps (pu), "10 % changes" in the paper."""

SETTLING_BAND_FRACTION = 0.02
"""Settling band half-width as a fraction of the step size (2 %)."""

LOADINGS = ("nominal", "heavy", "very-heavy")
"""Loadings of the paper's appendix, in the order of its operating points 1, 2, 3."""

LOAD_CODES = MappingProxyType(wiring.LOAD_CODES)  # the plant FMU's load parameter (fmus/wiring.py)
"""Value of the plant FMU's integer parameter ``load`` for each loading (docs/contracts.md)."""

MODELS = ("nonlinear", "linear")


@dataclass(frozen=True)
class Case:
    """One simulated situation: a scenario at one loading (and, for the fault, one duration).

    Attributes are in s and pu. ``pe2_ref_step`` and ``pm_step`` are step sizes applied at ``event_time``
    (0 when the scenario has no such step); ``fault_duration`` is 0 without a fault.
    """

    scenario: str
    load: str
    event_time: float
    stop_time: float
    model: str
    pe2_ref_step: float = 0.0
    pm_step: float = 0.0
    fault_duration: float = 0.0
    figure: str = ""
    paper: Mapping = field(default_factory=dict, compare=False, hash=False)

    @property
    def label(self) -> str:
        """Short unique name, e.g. ``pe2-step@nominal`` or ``fault-15ms@nominal``."""
        if self.fault_duration > 0:
            return f"{self.scenario}-{round(self.fault_duration * 1e3):g}ms@{self.load}"
        return f"{self.scenario}@{self.load}"

    @property
    def title(self) -> str:
        """Human-readable description for plot titles and report headings."""
        what = {
            "pe2-step": f"{self.pe2_ref_step:g} pu step in Pe2 reference",
            "pm-step": f"{self.pm_step:g} pu step in mechanical power",
            "fault": f"{self.fault_duration * 1e3:g} ms three-phase fault at the generator terminals",
        }[self.scenario]
        return f"{what}, {self.load} loading"

    @property
    def short_title(self) -> str:
        """What tells this case from the others of its scenario, e.g. ``heavy loading`` or ``12 ms, heavy loading``."""
        if self.fault_duration > 0:
            return f"{self.fault_duration * 1e3:g} ms, {self.load} loading"
        return f"{self.load} loading"

    @property
    def clearing_time(self) -> float | None:
        """Time the fault is cleared (s), or None without a fault."""
        return self.event_time + self.fault_duration if self.fault_duration > 0 else None

    @property
    def settling_band(self) -> float:
        """Half-width of the settling band for Pe2 (pu): 2 % of the step size.

        For reference steps it is 2 % of the reference step; for the Pm step 2 % of the Pm step; the fault has no
        size, so it uses 2 % of the 0.1 pu used by the other studies. One band, 0.002 pu, serves all cases.
        """
        size = abs(self.pe2_ref_step) or abs(self.pm_step) or STEP_SIZE
        return SETTLING_BAND_FRACTION * size

    def with_stop_time(self, stop_time: float) -> "Case":
        """The same case with another stop time (s), e.g. for a reduced CI grid."""
        if not stop_time > self.event_time:
            raise CosimError(f"stop time {stop_time:g} s must be after the disturbance at {self.event_time:g} s")
        return replace(self, stop_time=float(stop_time))

    def with_model(self, model: str) -> "Case":
        """The same case on another plant model (``nonlinear`` or ``linear``)."""
        allowed = SCENARIOS[self.scenario].models
        if model not in allowed:
            raise CosimError(f"scenario '{self.scenario}' runs on the {' or '.join(allowed)} plant, not '{model}'")
        return replace(self, model=model)

    def fmu_parameters(self) -> dict[str, float | int | bool]:
        """Start values of FMU parameters that set this case up, keyed ``<instance>.<variable>``.

        Every scenario parameter is given explicitly, zeros included, so a run does not depend on FMU defaults.
        A master must skip the entries of a slot that is switched off (no instance).
        """
        t = self.event_time
        return {
            "plant.load": LOAD_CODES[self.load],
            "plant.linear": self.model == "linear",
            "plant.pm_step_time": t,
            "plant.pm_step_size": self.pm_step,
            "plant.fault_start": t,
            "plant.fault_duration": self.fault_duration,
            "kpe2.ref_step_time": t,
            "kpe2.ref_step_size": self.pe2_ref_step,
            "kvdc.ref_step_time": t,
            "kvdc.ref_step_size": 0.0,
            "damping.ref_step_time": t,
            "damping.ref_step_size": 0.0,
        }


@dataclass(frozen=True)
class Scenario:
    """A named scenario and the cases (loadings, fault durations) the paper runs it at."""

    name: str
    description: str
    figures: str
    models: tuple[str, ...]
    cases: tuple[Case, ...]

    @property
    def loads(self) -> tuple[str, ...]:
        """Loadings this scenario applies to, in the paper's order."""
        return tuple(dict.fromkeys(c.load for c in self.cases))


def _axes(dPe2=None, dVdc=None, dw=None) -> dict:
    return {k: v for k, v in {"dPe2": dPe2, "dVdc": dVdc, "dw": dw}.items() if v is not None}


def _paper(figure: str, window: float, **axes) -> Mapping:
    """What the paper's figure shows: plotted window after the disturbance (s) and y-axis ranges (pu).

    Read from the tick labels of the PDF-extracted figures (not data). Fig. 17 plots omega, not dw; its range is
    given here as dw = omega - 1.
    """
    return MappingProxyType({"figure": figure, "window_s": window, "axes": MappingProxyType(_axes(**axes))})


def _build() -> dict[str, Scenario]:
    step_cases = {
        "pe2-step": [
            ("nominal", _paper("Fig. 13", 15.0, dPe2=(0, 0.12), dVdc=(-2.5e-3, 1e-3), dw=(-2.5e-4, 0.5e-4))),
            ("heavy", _paper("Fig. 14", 15.0, dPe2=(0, 0.12), dVdc=(-2e-3, 10e-3), dw=(-2e-4, 2e-4))),
            ("very-heavy", _paper("Fig. 15", 15.0, dPe2=(0, 0.2), dVdc=(-0.01, 0.01), dw=(-6e-4, 6e-4))),
        ],
        "pm-step": [
            ("nominal", _paper("Fig. 16 (a)", 10.0, dw=(-5e-3, 5e-3))),
            ("heavy", _paper("Fig. 16 (b)", 10.0, dw=(-2e-3, 3e-3))),
            ("very-heavy", _paper("Fig. 16 (c)", 15.0, dw=(-0.03, 0.02))),
        ],
    }
    scenarios = {}
    for name, rows in step_cases.items():
        size = {"pe2_ref_step": STEP_SIZE} if name == "pe2-step" else {"pm_step": STEP_SIZE}
        cases = tuple(
            Case(name, load, EVENT_TIME, STOP_TIME, "nonlinear", figure=paper["figure"], paper=paper, **size)
            for load, paper in rows
        )
        scenarios[name] = Scenario(
            name,
            "0.1 pu step in the line-2 power reference" if name == "pe2-step" else "0.1 pu step in mechanical power",
            "Figs. 13-15" if name == "pe2-step" else "Fig. 16",
            MODELS,
            cases,
        )
    fault_rows = [
        ("nominal", 0.010, _paper("Fig. 17 (a)", 10.0, dw=(-1e-4, 2e-4))),
        ("nominal", 0.015, _paper("Fig. 17 (b)", 10.0, dw=(-2e-4, 5e-4))),
        ("heavy", 0.012, _paper("Fig. 17 (c)", 5.0, dw=(-2e-3, 3e-3))),
    ]
    scenarios["fault"] = Scenario(
        "fault",
        "three-phase fault at the generator terminals (Vt = 0), then the pre-fault network returns",
        "Fig. 17",
        ("nonlinear",),
        tuple(
            Case("fault", load, EVENT_TIME, STOP_TIME, "nonlinear", fault_duration=d, figure=p["figure"], paper=p)
            for load, d, p in fault_rows
        ),
    )
    return scenarios


SCENARIOS: Mapping[str, Scenario] = MappingProxyType(_build())
"""The catalogue, keyed by scenario name."""

SCENARIO_NAMES = tuple(SCENARIOS)


def get_scenario(name: str) -> Scenario:
    """The scenario called ``name``; an unknown name raises :class:`CosimError` listing the valid ones."""
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        raise CosimError(f"unknown scenario {name!r}; valid scenarios: {', '.join(SCENARIO_NAMES)}") from None


def _check_load(load: str) -> str:
    if load not in LOAD_CODES:
        raise CosimError(f"unknown loading {load!r}; valid loadings: {', '.join(LOADINGS)}")
    return load


def cases(name: str | None = None, load: str | None = None) -> tuple[Case, ...]:
    """Cases of one scenario (or of all, with ``name=None``), optionally only at one loading.

    Asking for a loading the scenario does not apply to (the fault at very heavy loading) raises
    :class:`CosimError` naming the loadings it does apply to.
    """
    names = SCENARIO_NAMES if name is None else (get_scenario(name).name,)
    if load is not None:
        _check_load(load)
    selected = tuple(c for n in names for c in SCENARIOS[n].cases if load is None or c.load == load)
    if name is not None and load is not None and not selected:
        raise CosimError(
            f"scenario '{name}' is not run at {load} loading; it applies to: {', '.join(SCENARIOS[name].loads)}"
        )
    return selected


def get_case(label: str) -> Case:
    """The case called ``label`` (see :attr:`Case.label`), e.g. ``fault-12ms@heavy``."""
    for case in cases():
        if case.label == label:
            return case
    raise CosimError(f"unknown case {label!r}; valid cases: {', '.join(c.label for c in cases())}")
