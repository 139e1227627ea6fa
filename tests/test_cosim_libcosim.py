"""Cross-engine initialisation: libcosim passes the initial outputs once, and the master's Jacobi matches it exactly
when told to (``initial_sweeps=0``). The per-set cross-engine check (every set's case SSP file, to 1e-9) is in
tests/test_master_engines.py."""
import numpy as np

from cosim.master.compat.pythonfmu07 import before_foreign_instantiation
from cosim.master import Master
from cosim.master.algorithms import Jacobi
from fmus_for_tests.support import lag_fmu, loop_ssp  # noqa: F401


def _libcosim(system, seconds, step, outputs, instance="plant"):
    from fmus.validation import run_libcosim

    before_foreign_instantiation(system)  # PythonFMU 0.7.0 in-process: see cosim.master.compat
    if instance == "plant":
        return run_libcosim(system.file, seconds, step, outputs)
    return _run_libcosim_instance(system.file, seconds, step, outputs, instance)


def _run_libcosim_instance(ssp, seconds, step, outputs, instance):
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    step_ns, n = round(step * 1e9), round(seconds / step)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=step_ns)
    index = ex.slave_index_from_instance_name(instance)
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(index)}
    obs = CosimObserver.create_time_series(buffer_size=n + 10)
    ex.add_observer(obs)
    for name in outputs:
        obs.start_time_series(index, value_reference=refs[name], variable_type=CosimVariableType.REAL)
    assert ex.simulate_until(target_time=n * step_ns)
    out = {}
    for name in outputs:
        t_ns, _, values = obs.time_series_real_samples(index, refs[name], from_step=1, sample_count=n)
        out[name] = np.asarray(values)
    return np.asarray(t_ns) * 1e-9, out


def test_jacobi_with_libcosim_initialisation_equals_libcosim_on_a_loop_with_a_nonzero_start(loop_ssp):
    """The two-lag loop starts off equilibrium with an algebraic loop at t0: libcosim passes the initial outputs
    once (initial_sweeps=0 matches it exactly); the default makes the coupling consistent first."""
    with Master(loop_ssp, record=["a.y", "b.y"]) as master:
        same = master.run(stop=1.0, step=0.01, algorithm=Jacobi(initial_sweeps=0)).series
        default = master.run(stop=1.0, step=0.01, algorithm="jacobi").series
        times, theirs = _libcosim(master.system, 1.0, 0.01, ("y",), instance="a")
    # the same FMU, algorithm and step in both engines; only time doubles may differ in the last bit (libcosim
    # converts ns), which moves exp(-h/T) by ~eps: ~1e-15 per step over 100 steps
    assert np.max(np.abs(theirs["y"] - same["a.y"][1:])) <= 1e-12
    assert np.max(np.abs(theirs["y"] - default["a.y"][1:])) > 1e-4
