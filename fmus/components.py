"""Which FMUs exist, what each one bundles, and the slave script of each.

FMU names (file name and modelIdentifier):

* ``upfc_plant`` — the plant;
* ``upfc_damping`` — the damping controller, shared by every set;
* ``upfc_<set>_kpe2``, ``upfc_<set>_kvdc`` — the power-flow and DC-voltage controllers of a set.

Python module names inside an FMU are content-addressed: the slave script is ``<fmu>_<hash>`` and the runtime
package (see :mod:`fmus.runtime`) ``upfc_rt_<hash>``. pythonfmu looks the slave class up through ``sys.modules``,
so two FMUs whose modules share a name cannot live in one process with different code: distinct FMUs get distinct
names, and a rebuilt FMU with new content (a new mu design, an edited plant) never runs its predecessor's code.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RUNTIME = Path(__file__).resolve().parent / "runtime"
PLANT_PACKAGE = ROOT / "plant"
KERNEL_MODULE = ROOT / "controllers" / "lti_kernel.py"
EXPM_MODULE = ROOT / "controllers" / "expm.py"  # imported by the kernel as its sibling ``.expm``

PLANT_FMU = "upfc_plant"
DAMPING_FMU = "upfc_damping"

#: Files of the runtime package per kind of FMU: name inside the package -> source in this repository.
RUNTIME_CONTENT = {
    "controller": (("__init__.py", RUNTIME / "__init__.py"), ("fmu_base.py", RUNTIME / "fmu_base.py"),
                   ("native_host.py", RUNTIME / "native_host.py"),
                   ("controller_slave.py", RUNTIME / "controller_slave.py"), ("lti_kernel.py", KERNEL_MODULE),
                   ("expm.py", EXPM_MODULE)),
    "plant": (("__init__.py", RUNTIME / "__init__.py"), ("fmu_base.py", RUNTIME / "fmu_base.py"),
              ("native_host.py", RUNTIME / "native_host.py"),
              ("plant_slave.py", RUNTIME / "plant_slave.py"), ("physics", PLANT_PACKAGE)),
}


def controller_fmu_name(set_name: str, slot: str) -> str:
    """FMU name of the controller in ``slot`` of ``set_name`` (the damping controller is shared)."""
    return DAMPING_FMU if slot == "damping" else f"upfc_{set_name}_{slot}"


def set_fmu_names(set_name: str) -> dict[str, str]:
    """Instance name (slot) -> FMU name for one controller set."""
    return {"plant": PLANT_FMU, "kpe2": controller_fmu_name(set_name, "kpe2"),
            "kvdc": controller_fmu_name(set_name, "kvdc"), "damping": DAMPING_FMU}


def _source_files(src: Path) -> list[Path]:
    return sorted(p for p in src.rglob("*.py") if "__pycache__" not in p.parts) if src.is_dir() else [src]


def content_hash(entries) -> str:
    """SHA-256 over (name, file contents) of the bundled entries, directories walked in order."""
    h = hashlib.sha256()
    for name, src in entries:
        for f in _source_files(src):
            h.update(f"{name}/{f.relative_to(src) if src.is_dir() else ''}\0".encode())
            h.update(f.read_bytes())
    return h.hexdigest()


@dataclass(frozen=True)
class Component:
    """One FMU to build: its slave script (text) and its runtime package (name and content)."""

    name: str
    kind: str  # "plant" or "controller"
    script: str
    package: str
    runtime: tuple[tuple[str, Path], ...]
    controller: object = None  # controllers.definitions.Controller for controller FMUs

    @property
    def module(self) -> str:
        """Name of the slave script module inside the FMU (content-addressed)."""
        return f"{self.name}_{hashlib.sha256(self.script.encode()).hexdigest()[:10]}"

    def fingerprint(self, extra: str = "") -> str:
        """Hash of everything that goes into the FMU (script, runtime package, pythonfmu version)."""
        import pythonfmu

        h = hashlib.sha256()
        for part in (self.script, self.package, pythonfmu.__version__, extra):
            h.update(part.encode() + b"\0")
        return h.hexdigest()


def _runtime(kind: str) -> tuple[str, tuple[tuple[str, Path], ...]]:
    entries = RUNTIME_CONTENT[kind]
    return f"upfc_rt_{content_hash(entries)[:12]}", entries


def _floats(a) -> list:
    return np.asarray(a, dtype=float).tolist()


_PIN = "pin_module_globals(globals())  # pythonfmu 0.7 releases a borrowed reference to this dict per instance"


def controller_script(name: str, ctrl, set_label: str, package: str) -> str:
    """The slave script of one controller FMU: a subclass of ControllerSlave holding K's matrices and metadata."""
    A, B, C, D = ctrl.matrices
    info = ctrl.info
    spec = {
        "model_name": name,
        "description": (f"{ctrl.name} [{set_label}/{ctrl.slot}] of upfc-cosim: y = K(s)(r - u), "
                        f"u = {info.input}, y -> {info.output}. Source: {ctrl.source}"),
        "set": set_label,
        "slot": ctrl.slot,
        "measurement": info.input,
        "actuator": info.output,
        "input_unit": info.input_unit,
        "output_unit": info.output_unit,
        "sign": ctrl.sign,
        "A": _floats(A), "B": _floats(B), "C": _floats(C), "D": _floats(D),
    }
    class_name = "".join(part.capitalize() for part in name.split("_"))
    return "\n".join([
        f'"""{ctrl.name} [{set_label}/{ctrl.slot}] as an FMI 2.0 co-simulation slave.',
        "",
        "Generated by fmus.builder from controllers.definitions; do not edit.",
        '"""',
        "from pythonfmu import DefaultExperiment",
        f"from {package}.controller_slave import ControllerSlave",
        f"from {package}.fmu_base import pin_module_globals",
        "",
        "",
        f"class {class_name}(ControllerSlave):",
        f'    """{ctrl.name}: e = r - {info.input} -> {info.output}; {ctrl.sign}."""',
        "",
        "    default_experiment = DefaultExperiment(start_time=0.0, stop_time=5.0, step_size=1e-3)",
        f"    SPEC = {spec!r}",
        "",
        "",
        _PIN,
        "",
    ])


def plant_script(package: str) -> str:
    return "\n".join([
        '"""The SMIB + UPFC plant as an FMI 2.0 co-simulation slave (see the runtime package\'s plant_slave).',
        "",
        "Generated by fmus.builder; do not edit.",
        '"""',
        f"from {package}.fmu_base import pin_module_globals",
        f"from {package}.plant_slave import PlantSlave",
        "",
        "",
        "class UpfcPlant(PlantSlave):",
        '    """SMIB + UPFC plant (Taher et al. 2008 as reconstructed in upfc-cosim)."""',
        "",
        "",
        _PIN,
        "",
    ])


def plant_component() -> Component:
    package, runtime = _runtime("plant")
    return Component(PLANT_FMU, "plant", plant_script(package), package, runtime)


def controller_component(name: str, ctrl, set_label: str) -> Component:
    package, runtime = _runtime("controller")
    return Component(name, "controller", controller_script(name, ctrl, set_label, package), package, runtime,
                     controller=ctrl)


def components_for(sets) -> dict[str, Component]:
    """Every FMU the given controller sets need, by FMU name (plant and damping once)."""
    from controllers.definitions import controller_set

    out = {PLANT_FMU: plant_component()}
    for set_name in sets:
        ctrls = controller_set(set_name)
        for slot in ("kpe2", "kvdc"):
            name = controller_fmu_name(set_name, slot)
            out[name] = controller_component(name, ctrls[slot], set_name)
        if DAMPING_FMU not in out:
            out[DAMPING_FMU] = controller_component(DAMPING_FMU, ctrls["damping"], "all")
    return out
