"""Robustness maps and the worst-case table of a sweep's rows.

Maps: one PNG per scenario, one column per controller set, rows ITAE of Pe2 (pu s^2), peak |dw| (pu) and
stability over the P-Q plane. Each panel has its own colour bar (logarithmic when the values span more than a decade): sets can differ
by decades, and a shared scale would flatten the variation over the region that the maps are for; the
worst-case table compares the sets. When the points form a grid, each cell shows the worst value at that
node over its parameter draws (largest ITAE and |dw|, share of stable runs); otherwise every point is a marker.
Failed points are crosses; the region's outline is drawn on every panel.

Worst case: per (scenario, set), the number of points, stable runs and failures, and the worst ITAE_Pe2,
max |dw|, max |dVdc| and settling time with the point where each occurs (a settling time of None, "never within
the record", is the worst of all).
"""
from __future__ import annotations

import csv
import math
from collections import defaultdict
from pathlib import Path
from typing import Iterable, Sequence

from cosim.master.outputs import atomic_file


MAP_ROWS = (
    ("ITAE_Pe2", "ITAE of Pe2 (pu s$^2$)", "max"),
    ("max_abs_dw", r"peak $|\Delta\omega|$ (pu)", "max"),
    ("stable", "stable (share of runs)", "share"),
)


def _groups(rows: Iterable[dict]):
    by = defaultdict(list)
    for r in rows:
        by[(r["scenario"], r["set"])].append(r)
    return by


def _is_grid(rows: Sequence[dict]) -> tuple[list[float], list[float]] | None:
    ps = sorted({r["P"] for r in rows})
    qs = sorted({r["Q"] for r in rows})
    nodes = {(r["P"], r["Q"]) for r in rows}
    if len(ps) >= 2 and len(qs) >= 2 and len(nodes) == len(ps) * len(qs):
        return ps, qs
    return None


def _edges(values: list[float]) -> list[float]:
    if len(values) == 1:
        return [values[0] - 0.5, values[0] + 0.5]
    mids = [(a + b) / 2 for a, b in zip(values[:-1], values[1:])]
    return [2 * values[0] - mids[0], *mids, 2 * values[-1] - mids[-1]]


def _node_value(rows: list[dict], column: str, how: str):
    vals = [r[column] for r in rows if r["status"] == "ok" and r[column] is not None]
    if not vals:
        return math.nan
    if how == "share":
        return sum(1.0 for v in vals if v) / len(vals)
    return max(float(v) for v in vals)


def _scale(values, how):
    from matplotlib.colors import LogNorm, Normalize

    if how == "share":
        return Normalize(0.0, 1.0), "RdYlGn"
    pos = [v for v in values if math.isfinite(v) and v > 0]
    lo, hi = (min(pos), max(pos)) if pos else (1e-12, 1.0)
    if hi <= lo * (1 + 1e-9):
        lo, hi = lo / 1.5, hi * 1.5
    return (LogNorm(lo, hi) if hi > 10 * lo else Normalize(lo, hi)), "viridis"


def robustness_maps(rows: Sequence[dict], out_stem: str | Path, sets: Sequence[str] | None = None,
                    scenarios: Sequence[str] | None = None) -> list[Path]:
    """Write ``<out_stem>-maps-<scenario>.png`` for every scenario in ``rows``; returns the paths."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out_stem = Path(out_stem)
    groups = _groups(rows)
    scenarios = list(scenarios or dict.fromkeys(r["scenario"] for r in rows))
    sets = list(sets or dict.fromkeys(r["set"] for r in rows))
    written = []
    for scenario in scenarios:
        present = [s for s in sets if groups.get((scenario, s))]
        if not present:
            continue
        # matplotlib's object API on its own Agg canvas: no pyplot, no process-wide backend switch
        fig = Figure(figsize=(3.6 * len(present) + 1.2, 8.4), constrained_layout=True)
        FigureCanvasAgg(fig)
        axes = fig.subplots(len(MAP_ROWS), len(present), squeeze=False, sharex=True, sharey=True)
        for i, (column, title, how) in enumerate(MAP_ROWS):
            for j, s in enumerate(present):
                ax = axes[i][j]
                grp = groups[(scenario, s)]
                by_node = defaultdict(list)
                for r in grp:
                    by_node[(r["P"], r["Q"])].append(r)
                node_vals = {node: _node_value(rs, column, how) for node, rs in by_node.items()}
                norm, cmap = _scale(node_vals.values(), how)
                grid = _is_grid(grp)
                mappable = None
                if grid:
                    ps, qs = grid
                    z = np.full((len(qs), len(ps)), np.nan)
                    for (p, q), v in node_vals.items():
                        z[qs.index(q), ps.index(p)] = v if (how == "share" or v > 0) else np.nan
                    mappable = ax.pcolormesh(_edges(ps), _edges(qs), np.ma.masked_invalid(z), norm=norm, cmap=cmap,
                                             shading="flat")
                else:
                    pts = [(p, q, v) for (p, q), v in node_vals.items() if math.isfinite(v)]
                    if pts:
                        arr = np.array(pts)
                        mappable = ax.scatter(arr[:, 0], arr[:, 1], c=arr[:, 2], norm=norm, cmap=cmap, s=28,
                                              edgecolors="none")
                bad = [(r["P"], r["Q"]) for r in grp if r["status"] != "ok"]
                if bad:
                    ax.scatter(*zip(*bad), marker="x", color="black", s=30, linewidths=1.2)
                ps_all = [r["P"] for r in grp]
                qs_all = [r["Q"] for r in grp]
                ax.plot([min(ps_all), max(ps_all), max(ps_all), min(ps_all), min(ps_all)],
                        [min(qs_all), min(qs_all), max(qs_all), max(qs_all), min(qs_all)], color="0.3", lw=0.6)
                if mappable is not None:
                    fig.colorbar(mappable, ax=ax, label=title if j == len(present) - 1 else None, shrink=0.9)
                if i == 0:
                    ax.set_title(f"set {s}" + (f"  ({len(bad)} failed)" if bad else ""))
                if i == len(MAP_ROWS) - 1:
                    ax.set_xlabel("P (pu)")
                if j == 0:
                    ax.set_ylabel(f"Q (pu)\n{title.split(' (')[0]}")
        fig.suptitle(f"Robustness over the P-Q plane: {scenario}")
        path = out_stem.with_name(f"{out_stem.name}-maps-{scenario}.png")
        with atomic_file(path) as tmp:
            fig.savefig(tmp, dpi=110)
        written.append(path)
    return written


WORST_COLUMNS = ("scenario", "set", "points", "stable", "failed",
                 "worst_ITAE_Pe2", "at_P", "at_Q", "worst_max_abs_dw", "dw_at_P", "dw_at_Q",
                 "worst_max_abs_dVdc", "worst_settling_time_Pe2_s", "worst_point_id")


def worst_case(rows: Sequence[dict]) -> list[dict]:
    """One summary per (scenario, set): counts and the worst indices with where they occur (see module doc)."""
    out = []
    for (scenario, s), grp in _groups(rows).items():
        ok = [r for r in grp if r["status"] == "ok"]
        entry = {"scenario": scenario, "set": s, "points": len(grp), "stable": sum(1 for r in ok if r["stable"]),
                 "failed": len(grp) - len(ok)}
        itae = [r for r in ok if r["ITAE_Pe2"] is not None]
        w = max(itae, key=lambda r: r["ITAE_Pe2"]) if itae else None
        entry.update(worst_ITAE_Pe2=w and w["ITAE_Pe2"], at_P=w and w["P"], at_Q=w and w["Q"],
                     worst_point_id=w and w["point_id"])
        dw = [r for r in ok if r["max_abs_dw"] is not None]
        w = max(dw, key=lambda r: r["max_abs_dw"]) if dw else None
        entry.update(worst_max_abs_dw=w and w["max_abs_dw"], dw_at_P=w and w["P"], dw_at_Q=w and w["Q"])
        dv = [r["max_abs_dVdc"] for r in ok if r["max_abs_dVdc"] is not None]
        entry["worst_max_abs_dVdc"] = max(dv) if dv else None
        st = [r["settling_time_Pe2_s"] for r in ok]
        entry["worst_settling_time_Pe2_s"] = (None if any(v is None for v in st) else max(st)) if st else None
        out.append(entry)
    return out


def write_worst_case(table: Sequence[dict], path: str | Path) -> Path:
    path = Path(path)
    with atomic_file(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=WORST_COLUMNS, lineterminator="\n")
        w.writeheader()
        for entry in table:
            w.writerow({k: ("" if entry.get(k) is None else entry[k]) for k in WORST_COLUMNS})
    return path


def format_worst_case(table: Sequence[dict]) -> str:
    """A plain-text table of :func:`worst_case` for the terminal."""
    def f(v, spec=".4g"):
        return "-" if v is None else format(v, spec)

    head = (f"{'scenario':<12} {'set':<18} {'points':>6} {'stable':>6} {'failed':>6}  {'worst ITAE_Pe2':>14} "
            f"{'at (P, Q)':>14}  {'worst |dw|':>10} {'at (P, Q)':>14}  {'settling':>8}")
    lines = [head, "-" * len(head)]
    for e in table:
        settle = "never" if e["worst_settling_time_Pe2_s"] is None and e["points"] > e["failed"] else \
            f(e["worst_settling_time_Pe2_s"], ".2f")
        lines.append(
            f"{e['scenario']:<12} {e['set']:<18} {e['points']:>6} {e['stable']:>6} {e['failed']:>6}  "
            f"{f(e['worst_ITAE_Pe2']):>14} {_at(e['at_P'], e['at_Q']):>14}  {f(e['worst_max_abs_dw']):>10} "
            f"{_at(e['dw_at_P'], e['dw_at_Q']):>14}  {settle:>8}")
    return "\n".join(lines)


def _at(p, q) -> str:
    return "-" if p is None else f"({p:.3f}, {q:.3f})"
