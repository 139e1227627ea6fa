"""FMI 2.0 / 3.0 differences the execution needs: entry-point names, the calls that move one group of values
between the bus and an FMU, and FMI 3.0's ``fmi3DoStep`` behind FMI 2.0's ``do_step(c, t, h, flag)`` shape.

A group is the variables of one FMI type that one simulator sets (inputs) or gets (outputs) each step. Where the
FMU's C type is the bus's (FMI 2.0 Real/Integer/Boolean/Enumeration, FMI 3.0 Float64/Int32) the call is a
``functools.partial`` of the C function on the bus's own memory (no copy, the hot path); other widths and Strings
go through a small buffer. Every call returns the FMI status.
"""
from __future__ import annotations

import ctypes
from functools import partial

FMI2_TERMINATED = 3
"""fmi2StatusKind fmi2Terminated (fmi2GetBooleanStatus)."""

_FMI2_C = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "Enumeration": "Integer", "String": "String"}
_FMI3_C = {"Float64": ctypes.c_double, "Float32": ctypes.c_float, "Int32": ctypes.c_int32, "Int16": ctypes.c_int16,
           "UInt16": ctypes.c_uint16, "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8, "Boolean": ctypes.c_bool,
           "Enumeration": ctypes.c_int64}
_FMI3_NAME = {"Enumeration": "Int64"}
BUS_OF = {"Real": "real", "Integer": "int", "Boolean": "int", "Enumeration": "int", "String": "str"}
"""The master's type -> the bus that carries it (``real``: array('d'), ``int``: array('i'), ``str``: a list)."""

FMI3_ON_BUS = frozenset(_FMI3_C) | {"String"}
"""FMI 3.0 types the bus carries (Int64, UInt32, UInt64 do not fit its 32-bit integers; Binary and Clock: no)."""


def function_name(version: str, kind: str, fmi_type: str) -> str:
    """``fmi2SetReal``, ``fmi3GetFloat64``, ``fmi3SetInt64`` (an FMI 3.0 Enumeration): ``kind`` Set or Get."""
    if version.startswith("2."):
        return f"fmi2{kind}{_FMI2_C[fmi_type]}"
    return f"fmi3{kind}{_FMI3_NAME.get(fmi_type, fmi_type)}"


def group_call(sim, role: str, fmi_type: str, vrs, indices: list[int], bus):
    """The no-argument call that sets (``role`` "in") or gets ("out") ``vrs`` from / into ``bus[indices]``."""
    v3 = sim.fmi3
    fn = sim.function("Set" if role == "in" else "Get", fmi_type)
    n = len(indices)
    if fmi_type == "String":
        return _string_call(sim, fn, role, vrs, indices, bus, v3)
    direct = (not v3 and fmi_type != "String") or fmi_type in ("Float64", "Int32")
    if direct:
        ptr = ctypes.c_void_p(bus.buffer_info()[0] + bus.itemsize * indices[0])
        call = partial(fn, sim.c, vrs, n, ptr, n) if v3 else partial(fn, sim.c, vrs, n, ptr)
    else:
        buffer = (_FMI3_C[fmi_type] * n)()
        call = _buffered_set(sim, fn, vrs, n, buffer, indices, bus) if role == "in" else \
            _buffered_get(sim, fn, vrs, n, buffer, indices, bus)
    call.fmi_function = fn.__name__
    return call


def rebound(call, c):
    """``call`` on the instance handle ``c`` (after a new instantiation); buffered calls read it themselves."""
    if isinstance(call, partial):
        new = partial(call.func, c, *call.args[1:])
        new.fmi_function = call.fmi_function
        return new
    return call


def _buffered_set(sim, fn, vrs, n, buffer, indices, bus):
    pairs = tuple(enumerate(indices))

    def call():
        for k, i in pairs:
            buffer[k] = bus[i]
        return fn(sim.c, vrs, n, buffer, n)
    return call


def _buffered_get(sim, fn, vrs, n, buffer, indices, bus):
    pairs = tuple(enumerate(indices))

    def call():
        status = fn(sim.c, vrs, n, buffer, n)
        for k, i in pairs:
            bus[i] = buffer[k]
        return status
    return call


def _string_call(sim, fn, role, vrs, indices, bus, v3):
    n = len(indices)
    buffer = (ctypes.c_char_p * n)()
    tail = (n,) if v3 else ()
    pairs = tuple(enumerate(indices))
    if role == "in":
        def call():
            for k, i in pairs:
                buffer[k] = bus[i].encode("utf-8")
            return fn(sim.c, vrs, n, buffer, *tail)
    else:
        def call():
            status = fn(sim.c, vrs, n, buffer, *tail)
            if status <= 1:
                for k, i in pairs:
                    bus[i] = (buffer[k] or b"").decode("utf-8", "replace")
            return status
    call.fmi_function = fn.__name__
    return call


class Fmi3Step:
    """``fmi3DoStep`` called as ``step(c, t, h, flag)`` (FMI 2.0's shape, what the algorithms call).

    When the FMU sets ``terminateSimulation``, ``requests`` receives ``(simulator, t_end, complete)``: the time it
    reached (``lastSuccessfulTime``) and whether that is the end of the step; the status is returned as it was.
    """

    def __init__(self, sim, fn, requests: list):
        self.sim, self.fn, self.requests = sim, fn, requests
        self.event, self.terminate, self.early = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool()
        self.last = ctypes.c_double()
        self._refs = tuple(ctypes.byref(x) for x in (self.event, self.terminate, self.early, self.last))
        self._keep_history = ctypes.c_bool(False)  # the iterative algorithm rolls back: never promise otherwise
        self.__name__ = fn.__name__

    def __call__(self, c, t, h, flag):
        status = self.fn(c, t, h, self._keep_history, *self._refs)
        if self.terminate.value and status <= 1:
            t0, dt = (t.value if hasattr(t, "value") else t), (h.value if hasattr(h, "value") else h)
            reached = self.last.value
            self.requests.append((self.sim, reached, not self.early.value and reached >= t0 + dt * (1 - 1e-9)))
        return status
