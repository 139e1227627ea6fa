"""Issue 13, defect 3: the report's accuracy table and the tests use one definition of accuracy
(:func:`cosim.study.accuracy.trajectory_error`: the same instants, the macro steps after an event left out).

Synthetic records with a known answer: the reference steps by 0.1 pu at t_e = 1 s; the 'co-simulation' shows the
step one macro step late, then an alternating transient 0.01 (-1/2)^k pu that decays per step, plus a constant
offset of 1e-6 pu everywhere. Settled (10 steps left out) the error is 1e-6 + 0.01 / 2^10 pu exactly as computed
in floating point; the old table left out only the sample at t_e and reported 0.005 pu (k = 1).
"""
import numpy as np
import pytest

from cosim.study.accuracy import SETTLE_STEPS, trajectory_error
from cosim.study.report import RunRecord, accuracy_rows
from cosim.study.scenarios import get_case

H = 1e-3


def _records():
    case = get_case("pe2-step@nominal").with_stop_time(1.2)
    t = np.arange(1201) * H
    ref = np.where(t >= 1.0 - 1e-12, 0.1, 0.0)
    k = np.round((t - 1.0) / H).astype(int)
    cosim = np.where(k >= 1, 0.1 + 0.01 * (-0.5) ** np.clip(k, 0, None), 0.0) + 1e-6
    zeros = np.zeros_like(t)
    run = {"plant.dPe2": cosim, "plant.dVdc": zeros, "plant.dw": zeros}
    reference = {"plant.dPe2": ref, "plant.dVdc": zeros, "plant.dw": zeros}
    return case, t, run, reference


def test_report_table_is_the_tested_definition():
    case, t, run, reference = _records()
    record = RunRecord(case, "pi", t, run, {}, reference=(t, reference))
    (row,) = accuracy_rows([record])
    e = trajectory_error(t, run["plant.dPe2"], reference["plant.dPe2"], 1.0, H, events=[1.0])
    assert row[2] == e.max_settled == pytest.approx(1e-6 + 0.01 * 0.5 ** SETTLE_STEPS, rel=1e-9)
    assert row[5] == pytest.approx(e.max_settled / 0.1, rel=1e-12)
    assert row[8] == e.max == pytest.approx(0.1 - 1e-6, rel=1e-9)   # at t_e: the late jump itself
