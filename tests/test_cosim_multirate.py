"""Multi-rate, the exception: the published set's Kvdc (a gain of 3e4 with fast poles) sampled at 5 ms makes its
loop diverge, which the master reports as the plant's non-finite state. The pi and mu sets at 5 and 10 ms are in
tests/test_master_engines.py."""
import pytest

from cosim.master.errors import CosimError
from cosim.master import Master

BASE = 1e-3
SIGNALS = ("plant.dPe2", "plant.dVdc", "plant.dw")


def test_published_kvdc_cannot_be_sampled_at_5_ms(built_fmus):
    with Master(built_fmus / "published.ssp", record=list(SIGNALS)) as master:
        fine = master.run(stop=6.0, step=BASE, steps={"kpe2": 0.005, "damping": 0.005})
        assert fine.complete
        with pytest.raises(CosimError, match="component 'plant' .* non-finite"):
            master.run(stop=6.0, step=BASE, steps={"kvdc": 0.005})
