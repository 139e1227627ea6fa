"""Multi-rate: controllers communicating every 5 ms and 10 ms with the plant at 1 ms.

The runs stay stable and differ from the all-1 ms run only by the discretisation effect of the slower sampling:
first order in the controllers' step (the difference doubles from 5 ms to 10 ms) and small beside the response.
The published set's Kvdc (a gain of 3e4 with fast poles) is the exception: sampled at 5 ms its loop diverges.
"""
import numpy as np
import pytest

from cosim.errors import CosimError
from cosim.master import Master

STOP, BASE = 8.0, 1e-3
SIGNALS = ("plant.dPe2", "plant.dVdc", "plant.dw")


def _controllers_at(h):
    return {"kpe2": h, "kvdc": h, "damping": h}


@pytest.mark.parametrize("set_name", ["pi", "mu"])
def test_controllers_at_5_and_10_ms(built_fmus, set_name):
    from controllers.definitions import available_sets

    if set_name not in available_sets():
        pytest.skip(f"the {set_name} set is not available")
    with Master(built_fmus / f"{set_name}.ssp", record=list(SIGNALS)) as master:
        base = master.run(stop=STOP, step=BASE).series
        diff = {}
        for h in (0.005, 0.01):
            s = master.run(stop=STOP, step=BASE, steps=_controllers_at(h)).series
            assert s.complete and np.all(np.isfinite(s.values))
            assert np.max(np.abs(s["plant.dw"][s.time > STOP - 1.0])) < 2 * np.max(np.abs(base["plant.dw"]))
            diff[h] = {v: np.sum(np.abs(s[v] - base[v])) * BASE for v in SIGNALS}  # pu s
    for v in SIGNALS:
        assert 1.6 < diff[0.01][v] / diff[0.005][v] < 2.6, (v, diff)
    window = STOP - 1.0
    assert diff[0.01]["plant.dPe2"] < 0.01 * 0.1 * window  # below 1 % of the 0.1 pu step over the response


def test_published_kvdc_cannot_be_sampled_at_5_ms(built_fmus):
    with Master(built_fmus / "published.ssp", record=list(SIGNALS)) as master:
        fine = master.run(stop=6.0, step=BASE, steps={"kpe2": 0.005, "damping": 0.005})
        assert fine.complete
        with pytest.raises(CosimError, match="component 'plant' .* non-finite"):
            master.run(stop=6.0, step=BASE, steps={"kvdc": 0.005})
