"""The SMIB + UPFC plant of Taher et al. (2008), as reconstructed in ``docs/model.md``.

Physics only: parameters and assumptions, the exact network solve, the operating point, the nonlinear state
equations (with a terminal three-phase fault) and the closed-form linearisation. Knows no FMI and no controllers.

The names below are loaded on first use (PEP 562), so ``import plant.errors`` (which every command needs for its
error type) does not pull in SciPy.
"""
from importlib import import_module

_EXPORTS = {
    "UserInputError": "errors",
    "LOADINGS": "params", "UNCERTAINTY_REGION": "params", "Loading": "params", "PlantParams": "params",
    "resolve_loading": "params",
    "PlantModel": "model", "PlantOutputs": "model",
    "OperatingPoint": "operating_point", "operating_point": "operating_point",
    "LinearPlant": "linear", "LinearPlantModel": "linear", "electromechanical_mode": "linear",
    "linearise": "linear",
    "PlantStepper": "stepper", "Scenario": "stepper",
}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'plant' has no attribute {name!r}") from None
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
