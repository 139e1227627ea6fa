"""The SMIB + UPFC plant of Taher et al. (2008), as reconstructed in ``shared/spec/model.md``.

Physics only: parameters and assumptions, the exact network solve, the operating point, the nonlinear state
equations (with a terminal three-phase fault) and the closed-form linearisation. Knows no FMI and no controllers.
"""
from .errors import UserInputError
from .params import LOADINGS, UNCERTAINTY_REGION, Loading, PlantParams, resolve_loading
from .model import PlantModel, PlantOutputs
from .operating_point import OperatingPoint, operating_point

__all__ = ["UserInputError", "LOADINGS", "UNCERTAINTY_REGION", "Loading", "PlantParams", "resolve_loading",
           "PlantModel", "PlantOutputs", "OperatingPoint", "operating_point"]

from .linear import LinearPlant, LinearPlantModel, electromechanical_mode, linearise  # noqa: E402
from .stepper import PlantStepper, Scenario  # noqa: E402

__all__ += ["LinearPlant", "LinearPlantModel", "electromechanical_mode", "linearise", "PlantStepper", "Scenario"]
