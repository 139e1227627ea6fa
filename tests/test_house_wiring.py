"""fmus/wiring.py is the one table of the study's wiring: every user reads it (none keeps a copy), and what the
SSP writer puts in a built file is that table."""
from __future__ import annotations

from fmus import wiring


def test_every_user_reads_the_one_table():
    from controllers import definitions
    from cosim.study import monolithic, runner, scenarios, setspec
    from fmus import ssp

    assert ssp.CONNECTIONS is wiring.CONNECTIONS
    assert setspec.SLOTS is wiring.SLOTS and monolithic.SLOTS is wiring.SLOTS
    assert monolithic.MEASUREMENT is wiring.MEASUREMENT
    assert runner.PLANT_SIGNALS is wiring.PLANT_SIGNALS
    assert dict(scenarios.LOAD_CODES) == wiring.LOAD_CODES
    assert runner.LOCAL_MEASUREMENT == {s: ("plant", wiring.MEASUREMENT[s]) for s in wiring.SLOTS}
    assert tuple(definitions.SLOTS) == wiring.SLOTS          # controllers/ cannot import fmus/: equal, not shared
    # the monolithic reference's actuator indices into u = [mE, deltaE, mB, deltaB] (plant/contracts order)
    assert monolithic.ACTUATOR == {"kpe2": 2, "kvdc": 1, "damping": 2}
    assert monolithic.LOAD_NAMES == ("nominal", "heavy", "very-heavy")


def test_a_built_ssp_file_holds_the_table(built_fmus):
    from cosim.master.ssp import read_system

    system = read_system(built_fmus / "pi.ssp")
    got = {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in system.connections}
    assert got == set(wiring.CONNECTIONS) and len(system.connections) == 6
    for name in wiring.PLANT_SIGNALS:
        system.resolve(name)  # every recorded plant signal exists on the plant FMU (raises otherwise)
