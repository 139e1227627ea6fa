"""The monolithic reference: the same closed loop as the co-simulation, solved as one model without FMUs.

This is the yardstick the co-simulation is judged by, so it deliberately shares nothing with the master but the
scenario parameters: it imports the physics (``plant/``) and the controllers (``controllers/``) directly, while
the master's modules (structure, execution, algorithms, observers) never import this module or those packages.

Loop convention (docs/contracts.md): each controller slot maps e = r - u to y = K(s) e, the sign inside K;
u is the slot's local measurement, a deviation from the operating point: kpe2 reads ΔPe2 (pu), kvdc ΔVdc (pu),
damping Δω (pu). The plant receives ΔmB = y_kpe2 + y_damping (pu) and ΔδE = y_kvdc (rad).

- ``linear``: the plant linearisation and the controllers form one LTI system; the algebraic loop through the
  direct feed-throughs (a biproper Kpe2 and ∂Pe2/∂mB) is eliminated exactly, (I + Dc Dm S) y = ..., and the
  result is advanced by the exact zero-order-hold transition over each output step (references and Pm are steps
  at output instants, so this is exact to rounding).
- ``nonlinear``: the plant ODE and the controller states under ``scipy.integrate.solve_ivp`` (Radau, rtol 1e-10),
  integrated piecewise between scenario events; the algebraic loop is solved by Newton at every evaluation.

Scenario parameters use the FMU names of ``cosim.study.scenarios.Case.fmu_parameters`` (``plant.pm_step_size``, ...).
"""
from __future__ import annotations


from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from cosim.master.errors import CosimError
from plant import PlantModel, PlantParams, Scenario, linearise, operating_point

from fmus.wiring import ACTUATED, CUSTOM_LOAD, LOAD_CODES, MEASUREMENT, PLANT_INPUTS, SLOTS  # noqa: E402

LOAD_NAMES = tuple(sorted(LOAD_CODES, key=LOAD_CODES.get))   # index = the plant FMU's load code
ACTUATOR = {slot: PLANT_INPUTS.index(ACTUATED[slot]) for slot in SLOTS}   # index into u = [mE, δE, mB, δB]


@dataclass
class Trajectories:
    """Sampled results: ``time`` (s) and ``signals`` keyed ``<instance>.<variable>`` (pu, rad)."""

    time: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)


@dataclass(frozen=True)
class _Ctrl:
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: float
    ref_time: float
    ref_size: float

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def r(self, t: float) -> float:
        return self.ref_size if t >= self.ref_time else 0.0


def _controllers(slots: Mapping, parameters: Mapping) -> dict[str, _Ctrl]:
    out = {}
    for slot in SLOTS:
        ctrl = slots.get(slot)
        if ctrl is None:
            continue
        A, B, C, D = (np.atleast_2d(np.asarray(m, float)) for m in ctrl.matrices)
        out[slot] = _Ctrl(A, B.reshape(-1), C.reshape(-1), float(D[0, 0]),
                          float(parameters.get(f"{slot}.ref_step_time", 1.0)),
                          float(parameters.get(f"{slot}.ref_step_size", 0.0)))
    return out


def plant_setup(parameters: Mapping, plant_params: PlantParams | None = None):
    """(params, operating point, Scenario) from the plant's FMU parameters (``plant.load`` 0-2, or 3 with
    ``plant.P``, ``plant.Q``, ``plant.Vt0``)."""
    p = plant_params or PlantParams()
    code = int(parameters.get("plant.load", 0))
    if code in (0, 1, 2):
        op = operating_point(p, load=LOAD_NAMES[code])
    elif code == CUSTOM_LOAD:
        op = operating_point(p, P=parameters.get("plant.P"), Q=parameters.get("plant.Q"),
                             Vt=parameters.get("plant.Vt0"))
    else:
        raise CosimError(f"plant.load={code}: expected 0 (nominal), 1 (heavy), 2 (very-heavy) or 3 (custom P, Q, Vt0)")
    sc = Scenario(pm_step_time=float(parameters.get("plant.pm_step_time", 1.0)),
                  pm_step_size=float(parameters.get("plant.pm_step_size", 0.0)),
                  fault_start=float(parameters.get("plant.fault_start", 1.0)),
                  fault_duration=float(parameters.get("plant.fault_duration", 0.0)))
    return p, op, sc


def simulate(slots: Mapping, parameters: Mapping, stop: float, step: float, model: str = "nonlinear",
             plant_params: PlantParams | None = None, interrupt=None) -> Trajectories:
    """Simulate the closed loop with controllers ``slots`` ({slot: Controller or None}) to ``stop`` (s),
    sampled every ``step`` (s).

    ``interrupt`` (:class:`cosim.master.interrupts.Interrupt`, Ctrl-C / SIGTERM): a signal is recorded, and the
    run raises :class:`~cosim.master.errors.Interrupted` with the model time (s) it had reached at its next check:
    every right-hand-side evaluation of the integrator, every step of the linear recursion, and before the
    nonlinear outputs, evaluated for every sample at once (all far below a second of wall time apart)."""
    if interrupt is not None:
        with interrupt.deferred():
            return _simulate(slots, parameters, stop, step, model, plant_params, interrupt)
    return _simulate(slots, parameters, stop, step, model, plant_params, None)


def _check(interrupt, t: float) -> None:
    if interrupt is not None and interrupt.requested:
        interrupt.check(float(t))


def _simulate(slots, parameters, stop, step, model, plant_params, interrupt) -> Trajectories:
    n_steps = round(stop / step)
    if not (step > 0 and stop > 0) or abs(n_steps * step - stop) > 1e-9 * stop:
        raise CosimError(f"stop time {stop:g} s is not a whole number of steps of {step:g} s")
    if model not in ("linear", "nonlinear"):
        raise CosimError(f"plant model {model!r}: expected 'linear' or 'nonlinear'")
    p, op, sc = plant_setup(parameters, plant_params)
    ctrls = _controllers(slots, parameters)
    time = np.arange(n_steps + 1) * step
    if model == "linear":
        if sc.fault_duration > 0:
            raise CosimError("a fault needs the nonlinear plant: expected --model nonlinear")
        sig = _simulate_linear(p, op, sc, ctrls, time, step, interrupt)
    else:
        sig = _simulate_nonlinear(p, op, sc, ctrls, time, interrupt)
    return Trajectories(time, sig, {"engine": "monolithic", "model": model, "Pe2_0": op.Pe2, "Vdc_0": op.Vdc})


# ---------------------------------------------------------------------------------------------------------------
# linear closed loop
# ---------------------------------------------------------------------------------------------------------------

def closed_loop_matrices(p: PlantParams, op, ctrls: Mapping[str, _Ctrl]):
    """The closed loop dX/dt = Acl X + Bcl w, outputs Y = Ccl X + Dcl w, with X = [x_plant, x_kpe2, x_kvdc,
    x_damping], w = [r_kpe2, r_kvdc, r_damping, ΔPm], and output names."""
    lin = linearise(p, op)
    meas_rows = {"dPe2": (lin.out_C["Pe2"], lin.out_D["Pe2"]), "dVdc": (lin.out_C["Vdc"], lin.out_D["Vdc"]),
                 "dw": (lin.out_C["dw"], lin.out_D["dw"])}
    active = [s for s in SLOTS if s in ctrls]
    k = len(active)
    sizes = [ctrls[s].n for s in active]
    N = 5 + sum(sizes)
    Cm = np.array([meas_rows[MEASUREMENT[s]][0] for s in active]).reshape(k, 5)
    Dm = np.array([meas_rows[MEASUREMENT[s]][1] for s in active]).reshape(k, 4)
    S = np.zeros((4, k))
    for j, s in enumerate(active):
        S[ACTUATOR[s], j] = 1.0
    Cc = np.zeros((k, N))
    Dc = np.diag([ctrls[s].D for s in active]) if k else np.zeros((0, 0))
    off = 5
    for j, s in enumerate(active):
        Cc[j, off:off + sizes[j]] = ctrls[s].C
        off += sizes[j]
    # y = Cc X + Dc (R w - Cm x - Dm S y)  ->  L y = Cc X - Dc Cm x + Dc R w
    L = np.eye(k) + Dc @ Dm @ S
    R = np.zeros((k, 4))
    for j, s in enumerate(active):
        R[j, SLOTS.index(s)] = 1.0
    Px = np.hstack([np.eye(5), np.zeros((5, N - 5))])
    Ly = np.linalg.solve(L, Cc - Dc @ Cm @ Px) if k else np.zeros((0, N))
    Lw = np.linalg.solve(L, Dc @ R) if k else np.zeros((0, 4))
    Ew = np.zeros((5, 4))
    Ew[:, 3] = lin.E
    Acl = np.zeros((N, N))
    Bcl = np.zeros((N, 4))
    Acl[:5, :5] = lin.A
    Acl[:5] += lin.B @ S @ Ly
    Bcl[:5] = lin.B @ S @ Lw + Ew
    # controller states: dxc = Ac xc + Bc e, e = R w - Cm x - Dm S y
    E_X = -Cm @ Px - Dm @ S @ Ly
    E_w = R - Dm @ S @ Lw
    off = 5
    for j, s in enumerate(active):
        c = ctrls[s]
        sl = slice(off, off + c.n)
        Acl[sl, sl] += c.A
        Acl[sl] += np.outer(c.B, E_X[j])
        Bcl[sl] += np.outer(c.B, E_w[j])
        off += c.n
    outputs = {}
    u_X = S @ Ly
    u_w = S @ Lw
    for name in ("Pe2", "Vdc", "dw", "delta", "Vt", "Pe"):
        Cr, Dr = lin.out_C[name], lin.out_D[name]
        outputs[name] = (Cr @ Px + Dr @ u_X, Dr @ u_w)
    for j, s in enumerate(active):
        outputs[f"{s}.y"] = (Ly[j], Lw[j])
    return Acl, Bcl, outputs, active


def _simulate_linear(p, op, sc, ctrls, time, step, interrupt=None):
    Acl, Bcl, outputs, active = closed_loop_matrices(p, op, ctrls)
    N = Acl.shape[0]
    aug = np.zeros((N + 4, N + 4))
    aug[:N, :N] = Acl * step
    aug[:N, N:] = Bcl * step
    phi = expm(aug)
    Ad, Bd = phi[:N, :N], phi[:N, N:]
    W = np.zeros((len(time), 4))
    for j, s in enumerate(SLOTS):
        if s in ctrls:
            W[:, j] = [ctrls[s].r(t) for t in time]
            _check(interrupt, 0.0)
    W[:, 3] = [sc.Pm(t, 0.0) for t in time]
    X = np.zeros((len(time), N))
    for i in range(len(time) - 1):
        _check(interrupt, time[i])
        X[i + 1] = Ad @ X[i] + Bd @ W[i]
    base = {"Pe2": op.Pe2, "Vdc": op.Vdc, "dw": 0.0, "delta": op.delta, "Vt": op.Vt, "Pe": op.Pm}
    sig = {}
    for name, (Cx, Dw) in outputs.items():
        val = X @ Cx + W @ Dw
        if name in base:
            sig[f"plant.{name}"] = base[name] + val
        else:
            sig[name] = val
    sig["plant.dPe2"] = sig["plant.Pe2"] - op.Pe2
    sig["plant.dVdc"] = sig["plant.Vdc"] - op.Vdc
    return _ordered(sig)


# ---------------------------------------------------------------------------------------------------------------
# nonlinear closed loop
# ---------------------------------------------------------------------------------------------------------------

class _NonlinearLoop:
    def __init__(self, p, op, sc, ctrls):
        self.model = PlantModel(p, op)
        self.op, self.sc, self.ctrls = op, sc, ctrls
        self.active = [s for s in SLOTS if s in ctrls]
        self.offsets = {}
        off = 5
        for s in self.active:
            self.offsets[s] = slice(off, off + ctrls[s].n)
            off += ctrls[s].n
        self.N = off

    def inputs(self, t, X, faulted):
        """Controller outputs y (solving the algebraic loop through kpe2) and the plant input u."""
        op = self.op
        x = tuple(X[:5].tolist())   # Python floats: NumPy scalars would make every complex product several times slower
        y = {}
        meas_static = {"dVdc": x[4] - op.Vdc, "dw": x[1]}
        for s in ("kvdc", "damping"):
            if s in self.ctrls:
                c = self.ctrls[s]
                y[s] = float(c.C @ X[self.offsets[s]]) + c.D * (c.r(t) - meas_static[MEASUREMENT[s]])

        def u_of(y_kpe2):
            mB = op.mB + y_kpe2 + y.get("damping", 0.0)
            return (op.mE, op.deltaE + y.get("kvdc", 0.0), mB, op.deltaB)

        if "kpe2" in self.ctrls:
            c = self.ctrls["kpe2"]
            free = float(c.C @ X[self.offsets["kpe2"]])
            r = c.r(t)
            if c.D == 0.0:
                y["kpe2"] = free
            else:
                def g(v):
                    return v - free - c.D * (r - (self.model.outputs(x, u_of(v), faulted).Pe2 - op.Pe2))
                v = free + c.D * (r - (self.model.outputs(x, u_of(free), faulted).Pe2 - op.Pe2))
                for _ in range(50):
                    gv = g(v)
                    h = 1e-7 * max(1.0, abs(v))
                    dg = (g(v + h) - gv) / h
                    v_new = v - gv / dg
                    if abs(v_new - v) <= 1e-15 * max(1.0, abs(v)):
                        v = v_new
                        break
                    v = v_new
                else:
                    raise CosimError(f"monolithic reference: the algebraic loop through kpe2 did not converge at "
                                     f"t={t:g} s")
                y["kpe2"] = v
        return y, u_of(y.get("kpe2", 0.0))

    def inputs_array(self, t, X, faulted):
        """:meth:`inputs` at many instants: ``t`` (n,) in s, ``X`` (N, n), ``faulted`` (n,) booleans; the same
        algebraic-loop iteration as :meth:`inputs`, element by element (an element stops once it has converged)."""
        op, n = self.op, len(t)
        t = np.asarray(t, float)
        y = {}
        meas_static = {"dVdc": X[4] - op.Vdc, "dw": X[1]}

        def r(c):
            return np.where(t >= c.ref_time, c.ref_size, 0.0)

        for s in ("kvdc", "damping"):
            if s in self.ctrls:
                c = self.ctrls[s]
                y[s] = c.C @ X[self.offsets[s]] + c.D * (r(c) - meas_static[MEASUREMENT[s]])

        def u_of(y_kpe2):
            mB = op.mB + y_kpe2 + y.get("damping", 0.0)
            return (np.full(n, op.mE), op.deltaE + y.get("kvdc", np.zeros(n)), mB, np.full(n, op.deltaB))

        x = X[:5]
        if "kpe2" in self.ctrls:
            c = self.ctrls["kpe2"]
            free = c.C @ X[self.offsets["kpe2"]]
            if c.D == 0.0:
                y["kpe2"] = free
            else:
                ref = r(c)

                def g(v, k):
                    xk = tuple(row[k] for row in x)
                    pe2 = self.model.outputs_array(xk, u_of_k(v, k), faulted[k]).Pe2
                    return v - free[k] - c.D * (ref[k] - (pe2 - op.Pe2))

                def u_of_k(v, k):
                    mB = op.mB + v + (y["damping"][k] if "damping" in y else 0.0)
                    dE = op.deltaE + (y["kvdc"][k] if "kvdc" in y else 0.0)
                    return (np.full(len(k), op.mE), dE, mB, np.full(len(k), op.deltaB))

                every = np.arange(n)
                v = free + c.D * (ref - (self.model.outputs_array(x, u_of(free), faulted).Pe2 - op.Pe2))
                k = every
                for _ in range(50):
                    vk = v[k]
                    gv = g(vk, k)
                    h = 1e-7 * np.maximum(1.0, np.abs(vk))
                    dg = (g(vk + h, k) - gv) / h
                    v_new = vk - gv / dg
                    v[k] = v_new
                    k = k[np.abs(v_new - vk) > 1e-15 * np.maximum(1.0, np.abs(vk))]
                    if not len(k):
                        break
                else:
                    raise CosimError(f"monolithic reference: the algebraic loop through kpe2 did not converge at "
                                     f"t={t[k[0]]:g} s")
                y["kpe2"] = v
        return y, u_of(y.get("kpe2", np.zeros(n)))

    def rhs(self, t, X, Pm, faulted):
        y, u = self.inputs(t, X, faulted)
        x = tuple(X[:5].tolist())
        dX = np.empty(self.N)
        dX[:5] = self.model.derivatives(x, u, Pm, faulted)
        out = None
        for s in self.active:
            c = self.ctrls[s]
            if s == "kpe2":
                out = out or self.model.outputs(x, u, faulted)
                meas = out.Pe2 - self.op.Pe2
            elif s == "kvdc":
                meas = x[4] - self.op.Vdc
            else:
                meas = x[1]
            dX[self.offsets[s]] = c.A @ X[self.offsets[s]] + c.B * (c.r(t) - meas)
        return dX


def _simulate_nonlinear(p, op, sc, ctrls, time, interrupt=None):
    loop = _NonlinearLoop(p, op, sc, ctrls)
    events = set(sc.events())
    for c in ctrls.values():
        if c.ref_size != 0.0:
            events.add(c.ref_time)
    stop = time[-1]
    cuts = [0.0] + sorted(e for e in events if 0.0 < e < stop) + [stop]
    X = np.zeros((len(time), loop.N))
    X0 = np.zeros(loop.N)
    X0[:5] = op.x0
    X[0] = X0
    state = X0
    for a, b in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (a + b)
        Pm, faulted = sc.Pm(mid, op.Pm), sc.faulted(mid)
        mask = (time > a + 1e-12) & (time <= b + 1e-12)
        t_eval = time[mask]
        ref_t = mid  # references are constant on (a, b)

        def f(t, Xv, Pm=Pm, faulted=faulted, ref_t=ref_t):
            _check(interrupt, t)
            return loop.rhs(ref_t, Xv, Pm, faulted)

        sol = solve_ivp(f, (a, b), state, method="Radau", t_eval=np.clip(t_eval, a, b), rtol=1e-10, atol=1e-12)
        if not sol.success:
            raise CosimError(f"monolithic reference: the nonlinear solver failed between t={a:g} s and {b:g} s: "
                             f"{sol.message}")
        X[mask] = sol.y.T
        state = sol.y[:, -1] if sol.t.size and sol.t[-1] == b else _final(f, a, b, state)
    return _nonlinear_signals(loop, sc, time, X, interrupt)


def _final(f, a, b, state):
    sol = solve_ivp(f, (a, b), state, method="Radau", rtol=1e-10, atol=1e-12)
    return sol.y[:, -1]


def _nonlinear_signals(loop, sc, time, X, interrupt=None):
    """The outputs at every sample, all samples at once (:meth:`_NonlinearLoop.inputs_array`)."""
    op = loop.op
    _check(interrupt, time[-1])        # the whole run is solved: its end is the time reached
    faulted = np.array([sc.faulted(t) for t in time], bool)
    y, u = loop.inputs_array(time, X.T, faulted)
    out = loop.model.outputs_array(X.T[:5], u, faulted)
    sig = {f"plant.{n}": np.array(getattr(out, n), float) for n in ("Pe2", "Vdc", "dw", "delta", "Vt", "Pe")}
    sig["plant.dPe2"] = sig["plant.Pe2"] - op.Pe2
    sig["plant.dVdc"] = sig["plant.Vdc"] - op.Vdc
    sig.update({f"{s}.y": y[s] for s in loop.active})
    return _ordered(sig)


def _ordered(sig: dict) -> dict:
    order = ["plant.Pe2", "plant.dPe2", "plant.Vdc", "plant.dVdc", "plant.dw", "plant.delta", "plant.Vt", "plant.Pe",
             "kpe2.y", "kvdc.y", "damping.y"]
    return {k: np.asarray(sig[k], float) for k in order if k in sig}


def closed_loop_eigenvalues(slots: Mapping, parameters: Mapping | None = None,
                            plant_params: PlantParams | None = None) -> np.ndarray:
    """Eigenvalues of the linear closed loop (1/s): the stability verdict of a set at a loading.

    No command calls it (the study judges its runs from their records, :func:`cosim.study.metrics.stability`); it
    stays as the reference model's linear verdict, the independent oracle the tests hold the sets, the signs of
    the published controllers and the mu design against (tests/test_monolithic.py, test_metrics_physics.py,
    test_design_mu.py), from the same closed-loop matrices the reference simulates."""
    p, op, _ = plant_setup(parameters or {}, plant_params)
    Acl, *_ = closed_loop_matrices(p, op, _controllers(slots, parameters or {}))
    return np.linalg.eigvals(Acl)


def is_stable(eigenvalues: np.ndarray, margin: float = 0.0) -> bool:
    """Every eigenvalue's real part below ``-margin`` (1/s): :func:`closed_loop_eigenvalues`' verdict."""
    return bool(np.all(np.real(eigenvalues) < -margin))


