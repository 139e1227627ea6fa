"""Opt-in compatibility with PythonFMU 0.7.0 FMUs that do not protect themselves: not used unless asked for.

PythonFMU 0.7.0's ``fmi2Instantiate`` (and its ``fmi2Reset``, which instantiates the slave class again) releases a
reference it does not own to the slave module's ``__dict__``. A slave script that keeps no other reference to its
globals has them freed and crashes its host later. The cure belongs in the FMU (this project's FMUs pin their own
globals: ``fmus/runtime/fmu_base.py`` ``pin_module_globals``); for FMUs built elsewhere, pass
:func:`donate_module_reference` as the execution's hook::

    from cosim.master import Master
    from cosim.master.compat.pythonfmu07 import donate_module_reference
    with Master("their.ssp", before_instantiate=donate_module_reference) as master:
        ...

This module, unlike the rest of the master, imports an FMU's own Python module into the host interpreter (from
the FMU's ``resources/``, which it puts on ``sys.path`` as pythonfmu itself does).
"""
from __future__ import annotations

import ctypes
import sys
from pathlib import Path

from cosim.master.execution import _unzip
from cosim.master.structure import System


def donate_module_reference(interface, unzip_dir: Path) -> None:
    """Work around PythonFMU 0.7.0 releasing a reference it does not own in ``fmi2Instantiate``.

    Its ``findClass`` ends with ``Py_DECREF`` of the dict it got from ``PyModule_GetDict`` (a borrowed
    reference), so every instantiation takes one reference from the slave module's ``__dict__``. A generated
    slave module that defines no functions holds its dict only through the module, so the dict is freed during
    the first instantiation and the interpreter later crashes in the garbage collector (measured here: segfaults
    in ``gc.collect`` after get/free-FMU-state loops; ``sys.getrefcount(module.__dict__)`` drops by one per
    instantiation). So, before each instantiation, import the slave module as pythonfmu will (from the FMU's
    resources) and give its dict the one reference pythonfmu is about to take.
    """
    if not (interface.generation_tool or "").startswith("PythonFMU 0.7.0"):
        return
    resources = unzip_dir / "resources"
    try:
        module_name = (resources / "slavemodule.txt").read_text().strip()
    except OSError:
        return
    module = sys.modules.get(module_name)
    if module is None:
        import importlib

        if str(resources) not in sys.path:
            sys.path.insert(0, str(resources))  # pythonfmu puts it there too
        try:
            module = importlib.import_module(module_name)
        except Exception:
            return  # pythonfmu will fail to import it as well, and say so
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(module.__dict__))


def before_foreign_instantiation(system: System) -> None:
    """Call before another FMI host in this process (libcosim) instantiates ``system``'s FMUs once each: gives
    every PythonFMU 0.7.0 slave module the reference that host's ``fmi2Instantiate`` will take (see
    :func:`donate_module_reference`)."""
    for name in system.component_names:
        interface = system.interfaces[name]
        donate_module_reference(interface, _unzip(interface.path))
