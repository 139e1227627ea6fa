"""Co-simulation algorithms: how one macro step from t_n to t_(n+1) is taken.

All three hold every input constant over a communication step (zero-order hold), so each is first-order
accurate in the macro step; they differ in which output value an input holds:

``jacobi``         every FMU steps with the outputs of t_n: all inputs lag one macro step.
``gauss-seidel``   FMUs step one after another in an order taken from the connection graph, each with the newest
                   outputs: an FMU later in the order sees its predecessors' outputs of t_(n+1), so each feedback
                   loop keeps the one-step lag only in one direction.
``iterative``      the macro step is repeated (rolled back through fmi2GetFMUstate / fmi2SetFMUstate) until every
                   input equals the output it is connected to at t_(n+1): no lag at all; algebraic loops through
                   direct feed-through are solved exactly (Newton on the coupling variables with a finite-difference
                   Jacobian that is reused while it converges, or plain fixed-point iteration).

Multi-rate (Jacobi and Gauss-Seidel): component ``c`` may step every ``rates[c]`` base steps (an integer >= 1);
it samples its inputs when it starts a step and publishes its outputs when it completes it.
"""
from __future__ import annotations

import ctypes
from typing import Mapping

import numpy as np

from cosim.master.errors import CosimError

_ERROR = 1


class Algorithm:
    """Base class: ``bind`` to an execution once per run, then ``initialize`` at t0 and ``step(n)`` repeatedly."""

    name = "algorithm"
    supports_multirate = True

    def __init__(self, initial_tolerance: float = 1e-12, initial_sweeps: int = 100):
        self.initial_tolerance = initial_tolerance
        self.initial_sweeps = initial_sweeps

    def bind(self, execution, clock, rates: Mapping[str, int]) -> None:
        """Prepare the per-step plan: ``clock(n)`` is t_n (s), ``rates`` the step multiple of every component."""
        self.ex = execution
        self.clock = clock
        self.sims = list(execution.simulators.values())
        self.rates = {name: int(rates.get(name, 1)) for name in execution.simulators}
        if not self.supports_multirate and any(m != 1 for m in self.rates.values()):
            raise CosimError(f"{execution.system.file}: the {self.name} algorithm needs one communication step for "
                             f"all components (got multiples {dict(self.rates)})")
        self._c_steps = {name: ctypes.c_double(clock(m) - clock(0)) for name, m in self.rates.items()}

    def order(self):
        return self.sims

    def initialize(self) -> None:
        """Read the outputs at t0 and pass them to the inputs; then, unless ``initial_sweeps`` is 0, sweep
        set-inputs / get-outputs until the bus stops changing, so that algebraic loops through direct
        feed-through start consistent. (libcosim does the single pass only: ``initial_sweeps=0`` matches it.)"""
        ex, t0 = self.ex, self.clock(0)
        ex.read_all(t0)
        for sim in self.order():
            ex.push(sim)
        if self.initial_sweeps == 0:
            return
        bus = ex.bus
        previous = bus.tobytes()
        for sweep in range(self.initial_sweeps):
            for sim in self.order():
                _call(sim.set_inputs, sim, "fmi2SetReal", t0)
                _call(sim.get_outputs, sim, "fmi2GetReal", t0)
                ex.check_finite(sim, t0)
                ex.push(sim)
            now = bus.tobytes()
            if now == previous:
                return
            a = np.frombuffer(now)
            change = np.max(np.abs(a - np.frombuffer(previous)) / (1.0 + np.abs(a)))
            if change <= self.initial_tolerance:
                return
            previous = now
        raise CosimError(f"{ex.system.file}: the coupling variables did not settle at t = {t0:.6g} s after "
                         f"{self.initial_sweeps} sweeps (an algebraic loop with gain >= 1?)")

    def step(self, n: int) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def _call(fn, sim, what, t):
    """One FMI call without arguments (a prepared get/set); a status worse than warning raises, naming it and t."""
    status = fn()
    if status > _ERROR:
        raise sim.failure(what, status, t)


def _advance(sim, set_inputs, do_step, c, ct, h, t) -> None:
    """fmi2SetReal of a component's inputs, then fmi2DoStep from t (s, also as the c_double ``ct``) over its step
    ``h``; a status worse than warning raises, naming the call and t. (The single-rate paths of Jacobi and
    Gauss-Seidel write these calls out instead: they are the hot loop the master's speed is measured on.)"""
    status = set_inputs()
    if status > _ERROR:
        raise sim.failure("fmi2SetReal", status, t)
    status = do_step(c, ct, h, 1)
    if status > _ERROR:
        raise sim.failure("fmi2DoStep", status, t)


class Jacobi(Algorithm):
    """All FMUs step in parallel from the outputs of t_n (libcosim's fixed-step algorithm)."""

    name = "jacobi"

    def bind(self, execution, clock, rates):
        super().bind(execution, clock, rates)
        self._plan = [(sim, sim.set_inputs, sim.do_step, sim.c, self._c_steps[sim.name], sim.get_outputs,
                       self.rates[sim.name]) for sim in self.sims]
        self._single_rate = all(m == 1 for m in self.rates.values())
        self._fast = [(sim, sim.set_inputs, sim.do_step, sim.c, self._c_steps[sim.name], sim.get_outputs,
                       sim.output_view) for sim in self.sims]
        self._copies = tuple(p for sim in self.sims for p in sim.pushes)
        self._plain = all(sim.plain for sim in self.sims)

    def step(self, n: int) -> None:
        t = self.clock(n)
        ct = ctypes.c_double(t)
        plan = self._plan
        ex = self.ex
        if self._single_rate:
            # the single-rate path is the hot one (its cost is benchmarked against a bare ctypes loop): the
            # calls are written out here, not through _advance/_call, to save two Python calls per FMU per step
            for sim, set_inputs, do_step, c, h, get_outputs, view in self._fast:
                status = set_inputs()
                if status > _ERROR:
                    raise sim.failure("fmi2SetReal", status, t)
                status = do_step(c, ct, h, 1)
                if status > _ERROR:
                    raise sim.failure("fmi2DoStep", status, t)
            t1 = self.clock(n + 1)
            for sim, set_inputs, do_step, c, h, get_outputs, view in self._fast:
                status = get_outputs()
                if status > _ERROR:
                    raise sim.failure("fmi2GetReal", status, t1)
                total = sum(view)
                if total - total != 0.0:
                    ex.check_finite(sim, t1)
            if self._plain:
                bus = ex.bus
                for d, j in self._copies:
                    bus[d] = bus[j]
            else:
                for sim in self.sims:
                    ex.push(sim)
            return
        for sim, set_inputs, do_step, c, h, get_outputs, m in plan:
            if n % m == 0:
                _advance(sim, set_inputs, do_step, c, ct, h, t)
        t1 = self.clock(n + 1)
        done = [entry for entry in plan if (n + 1) % entry[-1] == 0]
        for sim, set_inputs, do_step, c, h, get_outputs, m in done:
            _call(get_outputs, sim, "fmi2GetReal", t1)
            ex.check_finite(sim, t1)
        for entry in done:
            ex.push(entry[0])


class GaussSeidel(Algorithm):
    """FMUs step in sequence, each with the newest outputs of those before it.

    The order comes from the connection graph (:func:`connection_order`) unless ``order`` names it.
    """

    name = "gauss-seidel"

    def __init__(self, order: list[str] | None = None, **kwargs):
        super().__init__(**kwargs)
        self._requested_order = order

    def bind(self, execution, clock, rates):
        super().bind(execution, clock, rates)
        names = self._requested_order or connection_order(execution.system)
        unknown = set(names) ^ set(execution.simulators)
        if unknown:
            raise CosimError(f"{execution.system.file}: Gauss-Seidel order {names} must name every component "
                             f"exactly once (components: {', '.join(execution.simulators)})")
        self.sequence = [execution.simulators[n] for n in names]
        self._plan = [(sim, sim.set_inputs, sim.do_step, sim.c, self._c_steps[sim.name], sim.get_outputs,
                       self.rates[sim.name]) for sim in self.sequence]
        self._single_rate = all(m == 1 for m in self.rates.values())
        self._fast = [(sim, sim.set_inputs, sim.do_step, sim.c, self._c_steps[sim.name], sim.get_outputs,
                       sim.output_view, sim.pushes if sim.plain else None) for sim in self.sequence]

    def order(self):
        return self.sequence

    def step(self, n: int) -> None:
        t = self.clock(n)
        ct = ctypes.c_double(t)
        ex = self.ex
        push = ex.push
        check = ex.check_finite
        if self._single_rate:
            t1 = self.clock(n + 1)
            bus = ex.bus
            for sim, set_inputs, do_step, c, h, get_outputs, view, copies in self._fast:  # hot path: see Jacobi
                status = set_inputs()
                if status > _ERROR:
                    raise sim.failure("fmi2SetReal", status, t)
                status = do_step(c, ct, h, 1)
                if status > _ERROR:
                    raise sim.failure("fmi2DoStep", status, t)
                status = get_outputs()
                if status > _ERROR:
                    raise sim.failure("fmi2GetReal", status, t1)
                total = sum(view)
                if total - total != 0.0:
                    check(sim, t1)
                if copies is None:
                    push(sim)
                else:
                    for d, j in copies:
                        bus[d] = bus[j]
            return
        t1 = self.clock(n + 1)
        late = []
        for sim, set_inputs, do_step, c, h, get_outputs, m in self._plan:
            if n % m:
                if (n + 1) % m == 0:
                    late.append((sim, get_outputs))
                continue
            _advance(sim, set_inputs, do_step, c, ct, h, t)
            if m == 1:
                _call(get_outputs, sim, "fmi2GetReal", t1)
                check(sim, t1)
                push(sim)
        for sim, get_outputs in late:  # slower components publish when they reach t_(n+1)
            _call(get_outputs, sim, "fmi2GetReal", t1)
            check(sim, t1)
            push(sim)


class Iterative(Algorithm):
    """Repeat each macro step (with rollback) until the inputs equal the outputs they are connected to at t_(n+1).

    ``method``: ``"newton"`` (default; finite-difference Jacobian of the coupling map, reused while it converges)
    or ``"fixed-point"`` (with relaxation ``relaxation`` in (0, 1]). Converged when every coupling residual is
    at most ``tolerance * (1 + |value|)``; a step that needs more than ``max_iterations`` raises a CosimError
    naming the time, the worst variable and its residual. Needs ``canGetAndSetFMUstate`` from every FMU.
    ``extrapolate`` starts each step from the linear extrapolation of the last two converged couplings (else
    from the last one), which saves one FMU evaluation per step on smooth stretches.
    """

    name = "iterative"
    supports_multirate = False

    def __init__(self, method: str = "newton", tolerance: float = 1e-10, max_iterations: int = 20,
                 relaxation: float = 1.0, extrapolate: bool = True, **kwargs):
        super().__init__(**kwargs)
        if method not in ("newton", "fixed-point"):
            raise CosimError(f"unknown iteration method {method!r}; use 'newton' or 'fixed-point'")
        if not 0.0 < relaxation <= 1.0:
            raise CosimError(f"relaxation must be in (0, 1], got {relaxation}")
        self.method = method
        self.tolerance = tolerance
        self.max_iterations = max_iterations
        self.relaxation = relaxation
        self.extrapolate = extrapolate
        self.iterations = 0  # total over the run (for diagnostics)
        self.jacobians = 0

    def bind(self, execution, clock, rates):
        super().bind(execution, clock, rates)
        for sim in self.sims:
            if not sim.interface.can_get_and_set_state:
                raise CosimError(f"{execution.system.file}: {sim.label} cannot save and restore its state "
                                 f"(canGetAndSetFMUstate is false), which the iterative algorithm needs")
        self.sequence = [execution.simulators[n] for n in connection_order(execution.system)]
        # coupling variables: every connected Real input, with the simulator that owns it and the one feeding it
        owner, source = [], []
        index_of_input = {}
        names = []
        for conn in execution.system.connections:
            slot = execution.slots[f"{conn.end_element}.{conn.end_connector}"]
            if slot.bus != "real":
                continue
            index_of_input[slot.index] = len(owner)
            owner.append(conn.end_element)
            source.append(conn.start_element)
            names.append(f"{conn.end_element}.{conn.end_connector}")
        self.u_index = np.array(sorted(index_of_input), dtype=np.intp)
        order = [index_of_input[i] for i in self.u_index]
        self.u_owner = [owner[k] for k in order]
        self.u_source = [source[k] for k in order]
        self.u_names = [names[k] for k in order]
        # rounds of the block-wise finite-difference Jacobian: round r perturbs the r-th input of every simulator
        per_sim: dict[str, list[int]] = {}
        for k, o in enumerate(self.u_owner):
            per_sim.setdefault(o, []).append(k)
        self._rounds = [[cols[r] for cols in per_sim.values() if len(cols) > r]
                        for r in range(max((len(c) for c in per_sim.values()), default=0))]
        same = np.array([[self.u_source[i] == self.u_owner[j] for j in range(len(order))]
                         for i in range(len(order))], dtype=bool).reshape(len(order), len(order))
        self._same_block = same
        self._solve = None  # (I - J)^-1, kept while it converges
        self._last_u = None  # converged coupling of the previous step, and of the one before (the predictor)
        self._history = None
        self.iterations = 0
        self.jacobians = 0

    def initialize(self) -> None:
        super().initialize()

    def _evaluate(self, u: np.ndarray, t: float, ct, t1: float) -> np.ndarray:
        """Step every FMU from t with inputs ``u``; return G(u), the inputs' connected outputs at t1."""
        ex = self.ex
        bus = ex.bus
        idx = self.u_index
        for k, i in enumerate(idx):
            bus[i] = u[k]
        for sim in self.sequence:
            _advance(sim, sim.set_inputs, sim.do_step, sim.c, ct, self._c_steps[sim.name], t)
            _call(sim.get_outputs, sim, "fmi2GetReal", t1)
            ex.check_finite(sim, t1)
        for sim in self.sequence:
            ex.push(sim)
        return np.array([bus[i] for i in idx])

    def _rollback(self, states) -> None:
        for sim, state in zip(self.sequence, states):
            sim.set_state(state)

    def _jacobian(self, u, g, states, t, ct, t1) -> None:
        n = len(u)
        J = np.zeros((n, n))
        for cols in self._rounds:
            self._rollback(states)
            du = np.zeros(n)
            for j in cols:
                du[j] = 1e-6 * max(1.0, abs(u[j]))
            gp = self._evaluate(u + du, t, ct, t1)
            for j in cols:
                J[:, j] = np.where(self._same_block[:, j], (gp - g) / du[j], 0.0)
        self.jacobians += 1
        try:
            self._solve = np.linalg.inv(np.eye(n) - J)
        except np.linalg.LinAlgError:
            raise CosimError(f"{self.ex.system.file}: iterative algorithm: the coupling Jacobian is singular at "
                             f"t = {t:.6g} s") from None

    def step(self, n: int) -> None:
        t, t1 = self.clock(n), self.clock(n + 1)
        ct = ctypes.c_double(t)
        bus = self.ex.bus
        u = np.array([bus[i] for i in self.u_index])
        if u.size == 0:  # no Real coupling: one pass, nothing to iterate on, Integer/Boolean still transferred
            for sim in self.sequence:
                _advance(sim, sim.set_inputs, sim.do_step, sim.c, ct, self._c_steps[sim.name], t)
                _call(sim.get_outputs, sim, "fmi2GetReal", t1)
                self.ex.check_finite(sim, t1)
            for sim in self.sequence:
                self.ex.push(sim)
            return
        if self.extrapolate and self._history is not None:
            last, before = self._history
            u = 2.0 * last - before  # linear extrapolation of the converged coupling: O(h^2) first residual
        states = [sim.get_state() for sim in self.sequence]
        try:
            previous = None
            fresh = False
            for k in range(self.max_iterations + 1):
                if k:
                    self._rollback(states)
                g = self._evaluate(u, t, ct, t1)
                self.iterations += 1
                r = g - u
                err = np.abs(r) / (1.0 + np.abs(g))
                worst = float(err.max())
                if worst <= self.tolerance:
                    if self._last_u is not None:
                        self._history = (u, self._last_u)
                    self._last_u = u
                    return
                if k == self.max_iterations:
                    break
                if self.method == "fixed-point":
                    u = u + self.relaxation * r
                    continue
                if self._solve is None or (previous is not None and worst > 0.5 * previous and not fresh):
                    self._jacobian(u, g, states, t, ct, t1)
                    fresh = True
                else:
                    fresh = False
                previous = worst
                u = u + self._solve @ r
            j = int(err.argmax())
            raise CosimError(f"{self.ex.system.file}: the iterative algorithm ({self.method}) did not converge in "
                             f"the step from t = {t:.6g} s to {t1:.6g} s: after {self.max_iterations} iterations "
                             f"the coupling residual of {self.u_names[j]} is {abs(r[j]):.3g} "
                             f"(tolerance {self.tolerance:g} relative)")
        finally:
            for sim, state in zip(self.sequence, states):
                sim.free_state(state)


def connection_order(system) -> list[str]:
    """Gauss-Seidel order of the components, from the connection graph.

    Strongly connected groups are ordered so that every signal between groups flows forward (a topological order
    of the condensation). Inside a group (a feedback loop) the component with the most outgoing connections
    inside the group comes first (then: the most inputs from groups already ordered, then declaration order),
    and the others follow breadth-first along the connections: in a plant-and-controllers star the plant steps
    first and every controller then sees its newest outputs.
    """
    names = list(system.component_names)
    position = {n: i for i, n in enumerate(names)}
    succ: dict[str, list[str]] = {n: [] for n in names}
    out_degree = {n: 0 for n in names}
    for conn in system.connections:
        out_degree[conn.start_element] += 1
        if conn.end_element not in succ[conn.start_element]:
            succ[conn.start_element].append(conn.end_element)
    for n in names:
        succ[n].sort(key=position.get)

    # Tarjan's strongly connected components (iterative), emitted in reverse topological order
    index, low, on_stack, stack, comps = {}, {}, set(), [], []
    counter = [0]

    def strongconnect(v):
        work = [(v, iter(succ[v]))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        while work:
            node, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ[w])))
                    advanced = True
                    break
                if w in on_stack:
                    low[node] = min(low[node], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == node:
                        break
                comps.append(comp)

    for v in names:
        if v not in index:
            strongconnect(v)

    order: list[str] = []
    for comp in reversed(comps):  # Tarjan emits sinks first
        members = set(comp)
        done = set(order)
        first = min(comp, key=lambda n: (-sum(1 for c in system.connections
                                               if c.start_element == n and c.end_element in members),
                                          -sum(1 for c in system.connections
                                               if c.end_element == n and c.start_element in done),
                                          position[n]))
        seen, queue = [first], [first]
        while queue:
            node = queue.pop(0)
            for w in succ[node]:
                if w in members and w not in seen:
                    seen.append(w)
                    queue.append(w)
        seen += sorted(members - set(seen), key=position.get)
        order += seen
    return order


ALGORITHMS = {"jacobi": Jacobi, "gauss-seidel": GaussSeidel, "iterative": Iterative}


def make_algorithm(name: str, **options) -> Algorithm:
    """The algorithm called ``name`` (``jacobi``, ``gauss-seidel``, ``iterative``) with its options."""
    try:
        cls = ALGORITHMS[name]
    except KeyError:
        raise CosimError(f"unknown algorithm {name!r}; choose one of: {', '.join(ALGORITHMS)}") from None
    return cls(**options)
