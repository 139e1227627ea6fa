"""The study report: from already-computed runs to one ``report.md`` with its PNG figures beside it.

Nothing here runs a simulation: :func:`write_report` takes :class:`ReportInputs` (the runs' arrays and summaries,
the loop-at-a-time runs, the paper-vs-ours rows, timings) and writes Markdown tables and figures. The
orchestration that produces the inputs is :func:`cosim.study.report_runs.build_report` (the command,
``upfc-cosim report``, is a thin shell over it in cosim/cli/report.py).

Sections: paper vs ours (printed values and findings), the figures (Figs. 13-17 layout), performance indices,
peaks against the paper's figure axes, loop at a time, accuracy against the monolithic reference, timing, and the
definitions of the indices.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from cosim.study import plots
from cosim.study.metrics import SIGNALS, SUMMARY_KEYS, compare, get_signal
from cosim.master.outputs import write_text
from cosim.study.scenarios import SCENARIOS

DASH = "—"

INDEX_COLUMNS = {
    "IAE_Pe2": "IAE Pe2 (pu·s)",
    "ITAE_Pe2": "ITAE Pe2 (pu·s²)",
    "settling_time_Pe2_s": "settling Pe2 (s)",
    "overshoot_Pe2_pct": "overshoot Pe2 (%)",
    "max_abs_dVdc": "max |ΔVdc| (pu)",
    "max_abs_dw": "max |Δω| (pu)",
    "ITAE_dw": "ITAE Δω (pu·s²)",
    "stable": "stable",
}
"""Table headings (with units) for the ``summary.json`` keys."""

GRID_SCENARIOS = {"pm-step": ("dw",), "fault": ("dw",)}
"""Scenarios drawn as one figure with a column per case, and their rows (Figs. 16 and 17 show dw only);
every other scenario gets one figure per case with dPe2, dVdc and dw (Figs. 13-15)."""

PUBLISHED_TRACKING_TOLERANCE = 0.02
"""A set 'tracks' the Pe2 step if dPe2 ends within this fraction of the step (the 2 % band)."""


@dataclass
class RunRecord:
    """One co-simulated case for one controller set; ``reference`` is the monolithic solution, if computed."""

    case: object
    set_label: str
    time: np.ndarray
    signals: Mapping[str, np.ndarray]
    summary: Mapping[str, object]
    wall_s: float = math.nan
    reference: tuple | None = None
    reference_wall_s: float = math.nan


@dataclass
class LoopRecord:
    """One loop-at-a-time run: which controller set, which loops were closed, on which case, and its indices."""

    set_label: str
    closed: str
    spec_label: str
    case_label: str
    summary: Mapping[str, object]


@dataclass
class PaperRow:
    """A printed value or claim of the paper beside ours: ``verdict`` is e.g. 'agrees', 'differs', 'not reproduced'."""

    quantity: str
    paper: str
    ours: str
    verdict: str = ""


@dataclass
class ReportInputs:
    """Everything :func:`write_report` needs; tables are skipped (with a sentence saying so) when empty."""

    runs: Sequence[RunRecord]
    loops: Sequence[LoopRecord] = ()
    paper_rows: Sequence[PaperRow] = ()
    title: str = "upfc-cosim: reproduction of Taher et al. (2008)"
    command: str = "upfc-cosim report"
    notes: Sequence[str] = ()
    timing: Mapping[str, float] = field(default_factory=dict)


# ---- Markdown helpers --------------------------------------------------------------------------------------------


def fmt(value, digits: int = 4) -> str:
    """A table cell: ``None`` -> an em dash, booleans -> yes/**no**, small or large floats in e-notation."""
    if value is None:
        return DASH
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "**no**"
    if isinstance(value, (int, np.integer)):
        return str(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not math.isfinite(v):
            return DASH if math.isnan(v) else str(v)
        if v == 0:
            return "0"
        if 1e-3 <= abs(v) < 1e5:
            return f"{v:.{digits}g}"
        return f"{v:.{max(digits - 2, 1)}e}"
    return str(value)


def _cell(value) -> str:
    return fmt(value).replace("|", "\\|").replace("\n", " ")


def markdown_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    """A GitHub-flavoured Markdown table; cells formatted by :func:`fmt`, numbers right-aligned."""
    def numeric(j):
        return all(isinstance(r[j], (int, float, np.number)) and not isinstance(r[j], bool) for r in rows if r[j] is not None)

    align = ["---:" if rows and numeric(j) else "---" for j in range(len(header))]
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


class Markdown:
    """Accumulates a Markdown document: headings, paragraphs, tables, images (paths relative to the document)."""

    def __init__(self):
        self.parts: list[str] = []

    def heading(self, text: str, level: int = 2) -> None:
        self.parts.append("#" * level + " " + text)

    def paragraph(self, text: str) -> None:
        self.parts.append(text.strip())

    def table(self, header: Sequence[str], rows: Sequence[Sequence], caption: str | None = None) -> None:
        if caption:
            self.parts.append(caption)
        self.parts.append(markdown_table(header, rows))

    def figure(self, file_name: str, caption: str) -> None:
        self.parts.append(f"![{caption}]({file_name})\n\n*{caption}*")

    def text(self) -> str:
        return "\n\n".join(self.parts) + "\n"


# ---- tables ------------------------------------------------------------------------------------------------------


def indices_rows(runs: Sequence[RunRecord]) -> list[list]:
    """One row per run: case, set, then the ``summary.json`` indices in :data:`SUMMARY_KEYS` order."""
    return [[r.case.label, r.set_label, *(r.summary.get(k) for k in SUMMARY_KEYS)] for r in runs]


def loop_rows(loops: Sequence[LoopRecord]) -> list[list]:
    """One row per loop-at-a-time run."""
    keys = ("stable", "IAE_Pe2", "settling_time_Pe2_s", "max_abs_dVdc", "max_abs_dw", "ITAE_dw")
    return [[x.case_label, x.set_label, x.closed, *(x.summary.get(k) for k in keys)] for x in loops]


LOOP_HEADER = ["case", "set", "loops closed", "stable", INDEX_COLUMNS["IAE_Pe2"], INDEX_COLUMNS["settling_time_Pe2_s"],
               INDEX_COLUMNS["max_abs_dVdc"], INDEX_COLUMNS["max_abs_dw"], INDEX_COLUMNS["ITAE_dw"]]


def accuracy_rows(runs: Sequence[RunRecord]) -> list[list]:
    """Largest deviation of the co-simulation from the monolithic reference, per signal (absolute and relative)."""
    rows = []
    for r in runs:
        if r.reference is None:
            continue
        events = [r.case.event_time] + ([r.case.clearing_time] if r.case.clearing_time is not None else [])
        acc = compare(r.time, r.signals, *r.reference, events=events)
        rows.append([r.case.label, r.set_label,
                     *(acc[s]["max_abs_error"] for s in SIGNALS), *(acc[s]["relative"] for s in SIGNALS),
                     acc["dPe2"]["at_events"]])
    return rows


ACCURACY_HEADER = ["case", "set", "max err ΔPe2 (pu)", "max err ΔVdc (pu)", "max err Δω (pu)",
                   "rel. ΔPe2", "rel. ΔVdc", "rel. Δω", "max err ΔPe2 incl. event steps (pu)"]


def paper_axes_rows(runs: Sequence[RunRecord]) -> tuple[list[str], list[list]]:
    """Header and rows: per paper figure and signal, the paper's y-axis range beside each set's min … max.

    Our extremes are taken over the paper's plotted window after the disturbance. The ranges are read from the
    extracted figures' tick labels (:attr:`cosim.study.scenarios.Case.paper`): a response inside the range is
    consistent with the paper's curves, one marked *outside* is not.
    """
    labels = list(dict.fromkeys(r.set_label for r in runs))
    table: dict = {}
    for r in runs:
        paper = getattr(r.case, "paper", None) or {}
        for signal, (lo, hi) in (paper.get("axes") or {}).items():
            t = np.asarray(r.time, dtype=float)
            seg = get_signal(r.signals, signal)[(t >= r.case.event_time) & (t <= r.case.event_time + paper["window_s"])]
            if seg.size == 0 or not np.all(np.isfinite(seg)):
                cell = "not finite"
            else:
                low, high = float(np.min(seg)), float(np.max(seg))
                cell = f"{fmt(low)} … {fmt(high)}" + ("" if lo <= low and high <= hi else " *outside*")
            row = table.setdefault((r.case.label, signal), [paper["figure"], r.case.label, plots.Y_LABELS[signal],
                                                            f"{fmt(float(lo))} … {fmt(float(hi))}"] + [None] * len(labels))
            row[4 + labels.index(r.set_label)] = cell
    return ["paper figure", "case", "signal", "paper's axis range", *labels], list(table.values())


def tracking_findings(runs: Sequence[RunRecord], set_label: str = "published") -> list[PaperRow]:
    """Does ``set_label`` make Pe2 track the reference step? The paper's Figs. 13-15 show dPe2 reaching 0.1 pu."""
    findings = []
    for r in runs:
        step = getattr(r.case, "pe2_ref_step", 0.0)
        if r.set_label != set_label or not step:
            continue
        end = float(get_signal(r.signals, "dPe2")[-1])
        after = float(np.asarray(r.time)[-1]) - r.case.event_time
        tracks = math.isfinite(end) and abs(end - step) <= PUBLISHED_TRACKING_TOLERANCE * abs(step)
        findings.append(PaperRow(
            f"{set_label} set tracks the {step:g} pu Pe2 step ({r.case.short_title})",
            f"ΔPe2 reaches {step:g} pu within seconds ({r.case.figure})",
            f"ΔPe2 = {fmt(end)} pu {after:g} s after the step",
            "agrees" if tracks else "**differs**",
        ))
    return findings


def timing_rows(runs: Sequence[RunRecord]) -> list[list]:
    """Wall-clock time per controller set: runs, total and mean per run (the engine's and the reference's)."""
    rows = []
    for label in dict.fromkeys(r.set_label for r in runs):
        mine = [r for r in runs if r.set_label == label]
        cosim = [r.wall_s for r in mine if math.isfinite(r.wall_s)]
        ref = [r.reference_wall_s for r in mine if math.isfinite(r.reference_wall_s)]
        rows.append([label, len(mine), sum(cosim) if cosim else None, sum(cosim) / len(cosim) if cosim else None,
                     sum(ref) if ref else None])
    return rows


TIMING_HEADER = ["set", "runs", "runs total (s)", "per run (s)", "reference runs total (s)"]


# ---- figures -----------------------------------------------------------------------------------------------------


def _runs_by_case(runs: Sequence[RunRecord]) -> dict:
    grouped: dict = {}
    for r in runs:
        grouped.setdefault(r.case.scenario, {}).setdefault(r.case.label, (r.case, {}))[1][r.set_label] = (
            r.time, r.signals)
    return grouped


def write_figures(out_dir: Path, runs: Sequence[RunRecord]) -> list[tuple[str, str]]:
    """Draw the paper-layout figures into ``out_dir``; returns ``(file name, caption)`` in document order."""
    figures = []
    for scenario, by_case in _runs_by_case(runs).items():
        if scenario in GRID_SCENARIOS:
            columns = [(case.short_title, sets) for case, sets in by_case.values()]
            info = SCENARIOS.get(scenario)
            rows = " and ".join(plots.Y_LABELS[s].split(" (")[0] for s in GRID_SCENARIOS[scenario])
            caption = f"{info.figures}: {info.description}; {rows}" if info else scenario
            name = f"{scenario}.png"
            windows = [plots.paper_window(case) for case, _ in by_case.values()]
            plots.plot_grid(columns, out_dir / name, caption, signals=GRID_SCENARIOS[scenario], windows=windows)
            figures.append((name, caption))
        else:
            for case, sets in by_case.values():
                name = f"{case.label.replace('@', '-')}.png"
                plots.plot_case(sets, out_dir / name, case=case, window=plots.paper_window(case))
                figures.append((name, plots.case_title(case)))
    return figures


# ---- the document --------------------------------------------------------------------------------------------------

DEFINITIONS = """\
- Pe2 error e = r − ΔPe2, r the reference step (0 in the Pm-step and fault cases, where e is the deviation itself).
- IAE = ∫|e| dt and ITAE = ∫(t − t0)|e| dt from the disturbance t0 to the end, trapezoidal rule on the recorded
  samples; ITAE Δω likewise on Δω.
- Settling time: from t0 until |ΔPe2 − r| stays within 2 % of the 0.1 pu step (0.002 pu) to the end of the run;
  "—" if it never does within the run (e.g. no integral action on Pe2 after a Pm step).
- Overshoot: beyond the reference, in % of the step; "—" without a reference step.
- max |ΔVdc|, max |Δω| over the whole record.
- Stable: every signal finite, and no signal both with a tail envelope that grows (the last 20 % of the run after
  t0 against the 20 % before, by more than 0.1 %, unless below 1e-3 of its peak) and with a growing mode
  (real part > 1e-3 1/s, at least 10 % of that tail) identified by matrix pencil from the response after the
  last event. Slow modes (periods of 15-25 s here) make the envelope alone unreliable, nonlinear drifts the
  identification alone. A finite run cannot tell a marginal response from a very slow decay.
"""


def write_report(out_dir, inputs: ReportInputs) -> Path:
    """Write ``report.md`` and its PNG figures into ``out_dir``; return the path of ``report.md``."""
    started = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = list(inputs.runs)
    doc = Markdown()
    doc.heading(inputs.title, 1)
    sets = ", ".join(dict.fromkeys(r.set_label for r in runs))
    doc.paragraph(f"Generated by `{inputs.command}`: {len(runs)} runs ({len({r.case.label for r in runs})} cases × "
                  f"sets {sets}). Solid: first set; dashed: second.")
    for note in inputs.notes:
        doc.paragraph(note)

    doc.heading("Paper vs ours")
    paper_rows = list(inputs.paper_rows) + tracking_findings(runs)
    if paper_rows:
        doc.table(["quantity", "paper", "ours", "verdict"],
                  [[p.quantity, p.paper, p.ours, p.verdict] for p in paper_rows])
    else:
        doc.paragraph("No printed values were compared in this run.")

    doc.heading("Figures")
    for name, caption in write_figures(out_dir, runs):
        doc.figure(name, caption)

    doc.heading("Performance indices")
    doc.table(["case", "set", *(INDEX_COLUMNS[k] for k in SUMMARY_KEYS)], indices_rows(runs))

    axes_header, axes_rows = paper_axes_rows(runs)
    if axes_rows:
        doc.heading("Peaks against the paper's figure axes")
        doc.paragraph("The paper prints no numbers for its responses; its y-axis ranges (read from the tick "
                      "labels) bound its curves; beside them, each set's min … max over the same window after "
                      "the disturbance.")
        doc.table(axes_header, axes_rows)

    doc.heading("Loop at a time")
    if inputs.loops:
        doc.paragraph("Each loop closed alone (the other controller slots switched off), then all together. "
                      "The Pe2 reference lives in the kpe2 controller: with kpe2 off, the Pe2-step case is not "
                      "disturbed at all (its rows show the undisturbed plant); the Pm step disturbs every loop.")
        doc.table(LOOP_HEADER, loop_rows(inputs.loops))
    else:
        doc.paragraph("Not run.")

    doc.heading("Accuracy against the monolithic reference")
    acc = accuracy_rows(runs)
    if acc:
        doc.paragraph("Largest |co-simulation − monolithic| at the communication points (the same instants, no "
                      "interpolation), relative to the reference's peak, leaving out the 10 macro steps from each "
                      "event instant (the reference step, the fault's start and clearing): a zero-order-hold "
                      "coupling shows the reference's algebraic jump one step late, then an alternating transient "
                      "that decays per step (docs/master.md, Accuracy; the same definition the tests check). The "
                      "last column is the ΔPe2 maximum with those steps included.")
        doc.table(ACCURACY_HEADER, acc)
    else:
        doc.paragraph("No monolithic reference was computed in this run.")

    doc.heading("Timing")
    rows = timing_rows(runs)
    doc.table(TIMING_HEADER, rows)
    timing = dict(inputs.timing)
    timing["report writing (figures, tables) (s)"] = time.perf_counter() - started
    doc.table(["step", "wall-clock (s)"], [[k, v] for k, v in timing.items()])

    doc.heading("Definitions")
    doc.paragraph(DEFINITIONS)

    return write_text(out_dir / "report.md", doc.text())
