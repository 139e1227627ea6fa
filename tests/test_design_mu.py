"""The UPFC μ design: the shipped controllers/designs/mu.json re-checked from scratch.

μ is recomputed on the reconstructed plant at the design point; stability of the whole loop (damping closed) is
checked at the three loadings and the corners of the uncertainty region with two independent closed-loop
builders (the μ toolchain's and the monolithic reference's); the Pe2 step is simulated on the nonlinear monolithic
reference and compared with the PI set.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers.definitions import MU_DESIGN_FILE, controller_set
from controllers.mu import design as mu_design
from controllers.mu import upfc
from controllers.mu.analysis import mu_analysis
from controllers.mu.lti import lft_lower
from plant import PlantParams, linearise, operating_point

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def shipped():
    return mu_design.load(MU_DESIGN_FILE)


@pytest.fixture(scope="module")
def design_lin():
    p = PlantParams()
    pt = mu_design.DESIGN_POINT
    return linearise(p, operating_point(p, P=pt["P"], Q=pt["Q"], Vt=pt["Vt"]))


def test_design_file_has_the_promised_fields(shipped):
    for slot in ("kpe2", "kvdc"):
        e = shipped[slot]
        for key in ("A", "B", "C", "D", "order", "mu_upper", "full_order", "mu_upper_full", "iterations"):
            assert key in e, (slot, key)
        assert np.asarray(e["A"]).shape == (e["order"], e["order"])
        assert e["iterations"][0]["iteration"] == 1 and all("seconds" in it for it in e["iterations"])
    assert shipped["design_point"] == {"P": 1.0, "Q": 0.2, "Vt": 1.032}
    assert set(shipped["weights"]) == {"pe2", "vdc"}
    assert shipped["weights"]["pe2"]["Wd"] == 0.1 and shipped["weights"]["vdc"]["Wn"] == 0.05


@pytest.mark.parametrize("slot,loop,paper_order", [("kpe2", "pe2", 3), ("kvdc", "vdc", 5)])
def test_recomputed_mu_is_below_one_for_full_and_reduced_controllers(shipped, design_lin, slot, loop, paper_order):
    P, _, _, blocks = upfc.design_problem(design_lin, loop)
    for key, stored in ((f"{slot}_lti", "mu_upper"), (f"{slot}_full_lti", "mu_upper_full")):
        K = shipped[key]
        cl = lft_lower(P, K, 1, 1)
        assert cl.is_stable()
        ana = mu_analysis(cl, blocks, omega=np.logspace(-8, 5, 261))
        assert ana.peak_upper < 1.0
        # the stored peak came from the design's grid plus refinement; 20 points/decade here miss a peak of
        # quality Q by <= (Q ln(10)/20)^2 / 8, 1.6e-3 for Q <= 3
        assert ana.peak_upper == pytest.approx(shipped[slot][stored], rel=2e-3)
        # three scalar blocks: μ is exact; the lower bound's power iteration converges to 0.85^40 = 1.5e-3
        assert ana.peak_lower == pytest.approx(ana.peak_upper, rel=2e-3)
    assert shipped[slot]["order"] == paper_order
    # the reduced controller keeps the full one's feed-through (the algebraic loop through ∂Pe2/∂mB)
    # (carried over by the reduction, not refitted: equal to rounding; both went through the JSON file's repr)
    assert shipped[f"{slot}_lti"].D[0, 0] == pytest.approx(shipped[f"{slot}_full_lti"].D[0, 0], rel=1e-12)


def _corner_points():
    return mu_design.check_points()


@pytest.mark.parametrize("name,kw", _corner_points())
def test_mu_set_is_stable_at_loadings_and_corners(shipped, name, kw):
    from cosim.study.monolithic import closed_loop_eigenvalues, plant_setup  # noqa: F401  (independent builder)

    p = PlantParams()
    lin = linearise(p, operating_point(p, **kw))
    for suffix in ("_lti", "_full_lti"):
        cl = upfc.closed_loop(lin, shipped["kpe2" + suffix], shipped["kvdc" + suffix])
        assert cl.is_stable(), (name, suffix)
    if "load" in kw:
        code = {"nominal": 0, "heavy": 1, "very-heavy": 2}[kw["load"]]
        params = {"plant.load": code}
    else:
        params = {"plant.load": 3, "plant.P": kw["P"], "plant.Q": kw["Q"], "plant.Vt0": kw["Vt"]}
    ev = closed_loop_eigenvalues(controller_set("mu"), params)
    assert np.max(ev.real) < 0, name
    # the two builders agree on the loop's poles
    mine = np.sort_complex(upfc.closed_loop(lin, shipped["kpe2_lti"], shipped["kvdc_lti"]).poles())
    # eigenvalues of two realisations of one loop: ~eps ||A|| times the eigenvalue condition numbers (<= 1e6
    # for the non-normal controller blocks): ~1e-8 at ||A|| ~ 1e2
    assert np.allclose(np.sort_complex(ev), mine, rtol=1e-6, atol=1e-8)


def _indices(tr, step_time=1.0, size=0.1):
    t = tr.time
    dpe2 = tr.signals["plant.dPe2"]
    e = size * (t >= step_time) - dpe2
    m = t >= step_time
    tm = t[m] - step_time
    outside = np.abs(e[m]) > 0.02 * size
    settle = float(tm[np.where(outside)[0][-1]]) if outside.any() else 0.0
    return {"IAE": float(np.trapezoid(np.abs(e[m]), tm)), "ITAE": float(np.trapezoid(np.abs(e[m]) * tm, tm)),
            "settle": settle, "dVdc": float(np.max(np.abs(tr.signals["plant.dVdc"]))),
            "dw": float(np.max(np.abs(tr.signals["plant.dw"]))), "final": float(dpe2[-1])}


@pytest.fixture(scope="module")
def step_runs():
    from cosim.study.monolithic import simulate

    out = {}
    for code, load in enumerate(("nominal", "heavy", "very-heavy")):
        for name in ("mu", "pi"):
            params = {"plant.load": code, "kpe2.ref_step_time": 1.0, "kpe2.ref_step_size": 0.1}
            out[(load, name)] = _indices(simulate(controller_set(name), params, stop=15.0, step=0.01,
                                                  model="nonlinear"))
    return out


@pytest.mark.parametrize("load", ["nominal", "heavy", "very-heavy"])
def test_mu_set_tracks_the_pe2_step_in_seconds_and_beats_pi_on_tracking(step_runs, load):
    mu, pi = step_runs[(load, "mu")], step_runs[(load, "pi")]
    # integral action: 15 s after the step the remaining error is below 1 % of the step (half the 2 % band)
    assert mu["final"] == pytest.approx(0.1, abs=1e-3)
    assert mu["settle"] < 8.0                       # 2 % band within seconds
    assert pi["settle"] > 10.0                      # the PI set is still outside the band after 10 s
    assert mu["ITAE"] < 0.5 * pi["ITAE"]            # measured: about 4x lower
    assert mu["IAE"] < pi["IAE"]
    assert mu["dVdc"] < 0.5 * pi["dVdc"]            # measured: about 4x smaller DC-link excursion
    # ... but not everywhere: the mu set swings the rotor more than PI does (measured ~2.7x)
    assert mu["dw"] > pi["dw"]


def test_design_command_writes_a_loop_and_reports_errors_in_one_line(tmp_path):
    out = tmp_path / "pe2.json"
    cmd = [sys.executable, "-m", "cosim.cli", "design", "--loop", "pe2", "--max-iter", "3", "--tune-seconds", "0",
           "--quiet", "--out", str(out)]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    data = json.loads(out.read_text())
    assert "kpe2" in data and "kvdc" not in data
    assert data["kpe2"]["mu_upper"] < 1.0 and len(data["kpe2"]["iterations"]) <= 3
    assert "pe2" in r.stdout and "wrote" in r.stdout
    bad = subprocess.run(cmd[:-2] + ["--P", "5.0", "--out", str(tmp_path / "x.json")], cwd=ROOT,
                         capture_output=True, text=True, timeout=120,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr


@pytest.mark.slow
def test_full_design_reproduces_the_shipped_file(shipped):
    d = mu_design.design(log=lambda *a: None)
    for loop, slot in (("pe2", "kpe2"), ("vdc", "kvdc")):
        # the reduced order comes out of this run's D-K path, which moves with the library versions (the shipped
        # file was made with other ones: order 5 there, 7 with scipy 1.17 / slycot 0.7.1): bounded, not reproduced
        assert d.loops[loop].reduced.n <= max(8, shipped[slot]["order"])
        assert d.loops[loop].mu_reduced.peak_upper < 1.0
        # a rerun of D-K: each K-step bisects gamma to rtol 1e-3 and stalls at stall_rtol 1e-3; over the ~10
        # iterations the paths may part by one stall step each: 2e-2
        assert d.loops[loop].mu_full.peak_upper == pytest.approx(shipped[slot]["mu_upper_full"], rel=2e-2)
    assert all(v["stable"] for v in d.checks["stability_reduced"].values())
