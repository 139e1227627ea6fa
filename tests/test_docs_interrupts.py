"""The "Ctrl-C and SIGTERM" sections of docs/master.md and docs/sweep.md exist, and what master.md says the
Execution does is what it does (the sweep's claims are tested through the command in tests/test_interrupts.py)."""
from __future__ import annotations

import signal
from pathlib import Path

import numpy as np
import pytest

from cosim.master import Master
from cosim.master.algorithms import make_algorithm
from cosim.master.errors import Interrupted
from cosim.master.execution import Execution
from cosim.master.interrupts import Interrupt
from cosim.master.observers import Observer, TimeSeriesRecorder
from cosim.master.ssp import read_system
from fmus_for_tests.support import lag_fmu, loop_ssp  # noqa: F401

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.mark.parametrize("doc, words", [
    ("master.md", ["interrupt.deferred()", "Interrupted", ".time", "next step boundary", "What is kept"]),
    ("sweep.md", ["No row is stored for an unfinished point", "resumes", "exits 130"]),
])
def test_the_section_exists(doc, words):
    text = (DOCS / doc).read_text()
    start = text.index("Ctrl-C and SIGTERM\n")
    section = text[start:text.index("\n#", start)]
    assert all(w in section for w in words), [w for w in words if w not in section]


class StopAt(Observer):
    """Requests a stop (what the signal handler records) after macro step ``at``."""

    def __init__(self, interrupt, at):
        self.interrupt, self.at = interrupt, at

    def step_complete(self, n):
        if n == self.at:
            self.interrupt.request(signal.SIGTERM)


def test_the_execution_stops_at_the_step_boundary_and_keeps_what_master_md_says(loop_ssp):
    interrupt = Interrupt(raises=False)
    with Execution(read_system(loop_ssp), interrupt=interrupt) as ex:
        rec = TimeSeriesRecorder(["a.y"])
        with pytest.raises(Interrupted) as info:
            ex.run(make_algorithm("gauss-seidel"), step=0.01, stop=1.0, observers=[rec, StopAt(interrupt, 25)])
        assert isinstance(info.value, KeyboardInterrupt) and info.value.signum == signal.SIGTERM
        series = rec.series()
        # the step the request came in is finished, then the run stops: t = 25 x 10 ms (integer-ns clock)
        assert info.value.time == 0.25 and series.time[-1] == 0.25 and not series.complete
        assert all(sim.state == "running" for sim in ex.simulators.values())    # not terminated
        again = TimeSeriesRecorder(["a.y"])
        ex.run(make_algorithm("gauss-seidel"), step=0.01, stop=1.0, observers=[again],
               interrupt=Interrupt(raises=False))                                # the next run resets them
        assert again.series().complete and np.array_equal(again.series().values[:26], series.values)


def test_a_request_during_initialization_stops_at_the_start_time(loop_ssp):
    interrupt = Interrupt(raises=False)
    interrupt.request()
    with Execution(read_system(loop_ssp)) as ex, pytest.raises(Interrupted) as info:
        ex.run(make_algorithm("jacobi"), step=0.01, stop=1.0, start=0.0, interrupt=interrupt)
    assert info.value.time == 0.0


def test_master_run_lets_the_interrupt_through(loop_ssp):
    with Master(loop_ssp) as master:
        master.execution.interrupt = interrupt = Interrupt(raises=False)
        with pytest.raises(Interrupted) as info:
            master.run(stop=1.0, step=0.01, observers=[StopAt(interrupt, 10)])
    assert info.value.time == 0.1 and not hasattr(info.value, "partial")
