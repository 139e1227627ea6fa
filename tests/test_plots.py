"""Paper-layout figures: files exist, axes carry units, one set solid and the other dashed."""
import numpy as np
import pytest

from cosim.study import plots
from cosim.master.errors import CosimError
from cosim.study.scenarios import cases, get_case


def synthetic(tau, zeta=0.3, n=4001):
    t = np.linspace(0.0, 4.0, n)
    s = np.clip(t - 1.0, 0, None)
    osc = 1e-4 * np.exp(-zeta * 8 * s) * np.sin(8 * s)
    return t, {"plant.dPe2": 0.1 * (1 - np.exp(-s / tau)), "plant.dVdc": -3e-3 * osc / 1e-4 * 1e-1, "plant.dw": osc}


RUNS = {"mu": synthetic(0.3), "pi": synthetic(0.8)}


def test_case_figure_layout():
    case = get_case("pe2-step@nominal")
    fig = plots.case_figure(RUNS, plots.case_title(case))
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == ["ΔPe2 (pu)", "ΔVdc (pu)", "Δω (pu)"]
    assert axes[-1].get_xlabel() == "time (s)"
    for ax in axes:
        assert [line.get_linestyle() for line in ax.get_lines()] == ["-", "--"]
    legend = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert legend == ["μ-based (redesigned)", "classical PI (GA-tuned)"]
    assert fig._suptitle.get_text() == "Fig. 13: 0.1 pu step in Pe2 reference, nominal loading"
    # the data drawn are the runs' own samples
    np.testing.assert_array_equal(axes[2].get_lines()[1].get_ydata(), RUNS["pi"][1]["plant.dw"])


def test_plot_case_writes_png(tmp_path):
    """The PNG is the figure the layout test inspects, pixel for pixel, and its curves are drawn in every axes."""
    import matplotlib.image

    case = get_case("pe2-step@heavy")
    path = plots.plot_case(RUNS, tmp_path / "fig" / "pe2.png", case=case)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    png = np.round(matplotlib.image.imread(str(path)) * 255).astype(np.uint8)  # 8-bit RGBA, lossless
    fig = plots.case_figure(RUNS, plots.case_title(case))
    fig.set_dpi(plots.DPI)
    fig.canvas.draw()
    drawn = np.asarray(fig.canvas.buffer_rgba())
    assert png.shape == drawn.shape and np.array_equal(png, drawn)  # same size (figure inches x DPI), same pixels
    for ax in fig.axes:
        for line in ax.get_lines():
            line.set_visible(False)
    fig.canvas.draw()
    bare = np.asarray(fig.canvas.buffer_rgba())
    changed = np.any(png != bare, axis=-1)
    height = png.shape[0]
    for ax in fig.axes:
        x0, y0, x1, y1 = ax.get_window_extent().extents
        inside = changed[round(height - y1):round(height - y0), round(x0):round(x1)]
        # two curves across the axes mark at least the axes' width in pixels (one per column, dashed or not)
        assert inside.sum() >= (x1 - x0), ax.get_ylabel()


def test_grid_figure_has_a_column_per_loading(tmp_path):
    columns = [(c.short_title, RUNS) for c in cases("pm-step")]
    fig = plots.grid_figure(columns, "Fig. 16: speed deviation", signals=("dw",))
    assert len(fig.axes) == 3
    assert [ax.get_title() for ax in fig.axes] == ["nominal loading", "heavy loading", "very-heavy loading"]
    assert all(ax.get_ylabel() == "Δω (pu)" and ax.get_xlabel() == "time (s)" for ax in fig.axes)
    assert all(len(ax.get_lines()) == 2 for ax in fig.axes)
    full = plots.grid_figure(columns, "all", signals=plots.PAPER_SIGNALS)
    assert len(full.axes) == 9
    import matplotlib.image

    png = matplotlib.image.imread(str(plots.plot_grid(columns, tmp_path / "grid.png", "g")))
    width, height = full.get_size_inches() * plots.DPI
    assert png.shape[:2] == (round(height), round(width))  # the 9-axes figure, at the module's DPI
    assert np.mean(np.all(png[..., :3] < 0.5, axis=-1)) > 1e-3  # dark ink (axes, curves, text), not a blank canvas


def test_more_sets_and_diverged_runs():
    t, sig = synthetic(0.5)
    bad = dict(sig, **{"plant.dw": np.where(t > 3, np.inf, sig["plant.dw"])})
    runs = {"mu": (t, sig), "pi": (t, sig), "kpe2=pi,kvdc=published,damping=off": (t, bad)}
    fig = plots.case_figure(runs, "three sets")
    lines = fig.axes[2].get_lines()
    assert [line.get_linestyle() for line in lines] == ["-", "--", ":"]
    assert lines[2].get_label() == "kpe2=pi,kvdc=published,damping=off"
    assert np.isnan(lines[2].get_ydata()[-1])


def test_plot_errors():
    with pytest.raises(CosimError, match="cannot plot Vt"):
        plots.case_figure(RUNS, "x", signals=("Vt",))
    with pytest.raises(CosimError, match="no runs"):
        plots.case_figure({}, "x")
    with pytest.raises(CosimError, match="plant.dVdc"):
        plots.case_figure({"mu": (RUNS["mu"][0], {"dPe2": RUNS["mu"][0]})}, "x", signals=("dVdc",))


def test_paper_window_limits_the_time_axis_and_fits_y():
    case = get_case("fault-12ms@heavy")
    assert plots.paper_window(case) == (0.0, 6.0)  # Fig. 17 (c) shows 5 s after the fault
    t = np.linspace(0.0, 16.0, 16001)
    y = np.where(t > 10, 1.0, 1e-3 * np.sin(t))  # a jump outside the window must not set the scale
    runs = {"pi": (t, {"dPe2": y, "dVdc": y, "dw": y})}
    fig = plots.grid_figure([("12 ms", runs)], "w", signals=("dw",), windows=[plots.paper_window(case)])
    ax = fig.axes[0]
    assert ax.get_xlim() == (0.0, 6.0)
    assert -1.2e-3 < ax.get_ylim()[0] < -0.9e-3 and 0.9e-3 < ax.get_ylim()[1] < 1.2e-3
    short = {"pi": (t[:4001], {"dw": y[:4001]})}
    assert plots.case_figure(short, "s", signals=("dw",), window=(0.0, 6.0)).axes[0].get_xlim() == (0.0, 4.0)
    with pytest.raises(CosimError, match="2 time windows for 1 columns"):
        plots.grid_figure([("12 ms", runs)], "w", windows=[None, None])
