"""fsi: scenes, CLI and Python API of the SPH-FEM fluid-structure framework."""

from .api import build_scene, parameters, run
from .params import ParameterError

__all__ = ["ParameterError", "build_scene", "parameters", "run"]
