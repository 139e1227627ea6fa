"""An execution's documented state after an error (docs/master.md): after an ordinary failure (here a NaN output)
the next run resets every instance and gives the numbers of a fresh execution, bit for bit; after an fmi2Fatal the
instance is never called again and the next run refuses, naming it."""
import numpy as np
import pytest

from cosim.master import Master
from cosim.master.errors import CosimError
from fmus_for_tests.support import lag_fmu, loop_ssp  # noqa: F401


def test_reusable_after_an_ordinary_failure(loop_ssp):
    with Master(loop_ssp, record=["a.y", "b.y"]) as fresh:
        reference = fresh.run(stop=1.0, step=0.01)
    with Master(loop_ssp, record=["a.y", "b.y"]) as master:
        with pytest.raises(CosimError) as info:
            master.run(stop=1.0, step=0.01, parameters={"b.nan_time": 0.3})
        assert (info.value.component, info.value.variable) == ("b", "y")
        again = master.run(stop=1.0, step=0.01)
    assert np.array_equal(again.series.values, reference.series.values)


def test_unusable_after_a_fatal_error(loop_ssp):
    with Master(loop_ssp, record=["a.y", "b.y"]) as master:
        with pytest.raises(CosimError) as info:
            master.run(stop=1.0, step=0.01, parameters={"b.fail_time": 0.5})
        assert info.value.status == "fatal"
        with pytest.raises(CosimError) as again:
            master.run(stop=1.0, step=0.01)
    assert (again.value.component, again.value.fmi_function, again.value.status) == ("b", "fmi2Reset", "fatal")
    assert again.value.partial is not None and len(again.value.partial.series) == 0   # refused before any step
