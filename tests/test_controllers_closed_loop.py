"""Each loop's sign is the stabilising one (spec §6), checked on the linearised plant at every Table 2 loading."""
import itertools

import control
import numpy as np
import pytest

from controllers.definitions import controller_set
from plant import PlantParams, linearise, operating_point

LOADS = ("nominal", "heavy", "very-heavy")
SLOTS = ("kpe2", "kvdc", "damping")


def closed_loop_poles(load, set_name, signs=(1, 1, 1), use=SLOTS):
    """Poles of plant + controllers wired as in docs/contracts.md: e = r - y, mB = y_kpe2 + y_damping."""
    params = PlantParams()
    lin = linearise(params, operating_point(params, load=load))
    # plant inputs [deltaE, mB] -> outputs [Pe2, Vdc, dw]
    P = control.ss(lin.A, lin.B[:, [1, 2]], np.vstack([lin.C, [0, 1, 0, 0, 0]]),
                   np.vstack([lin.D[:, [1, 2]], [0, 0]]))
    ctrls = controller_set(set_name)
    zero = control.ss([], [], [], [[0.0]])
    K = control.append(*[(sign * ctrls[s].system if s in use else zero) for s, sign in zip(SLOTS, signs)])
    route = control.ss([], [], [], [[0, 1, 0], [1, 0, 1]])  # [kpe2, kvdc, damping] outputs -> [deltaE, mB]
    return control.feedback(P, route * K, sign=-1).poles()  # u = K (0 - y): negative feedback


@pytest.mark.parametrize("load", LOADS)
def test_damping_controller_alone_gives_the_design_damping_ratio(load):
    poles = closed_loop_poles(load, "pi", use=("damping",))
    em = [p for p in poles if 3.0 < p.imag < 20.0]
    assert len(em) == 1
    zeta = -em[0].real / abs(em[0])
    assert 0.45 < zeta < 0.55  # the paper's phase-compensation design value 0.5
    assert max(closed_loop_poles(load, "pi", signs=(1, 1, -1), use=("damping",)).real) > 3.0  # +Kd dw: unstable


@pytest.mark.parametrize("load", LOADS)
def test_only_the_chosen_sign_combination_of_the_pi_set_is_stable(load):
    stable = [s for s in itertools.product((1, -1), repeat=3) if max(closed_loop_poles(load, "pi", s).real) < 0]
    assert stable == [(1, 1, 1)]


@pytest.mark.parametrize("load", LOADS)
def test_published_set_is_stable_but_its_kpe2_barely_acts(load):
    poles = closed_loop_poles(load, "published")
    assert max(poles.real) < 0
    assert max(poles.real) > -1e-4  # Kpe2's integrator pole hardly moves: the printed Kpe2 is too weak to track
