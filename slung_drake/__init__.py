"""slung_drake: a multirotor with a cable-suspended load, as a Drake block diagram.

Frames follow the paper: inertial z points down, thrust is negative (docs/model.md, section
"Frames, units and signs"). The package is arranged by concern, in layers that import only
downward (docs/architecture.md): ``physics``, ``control`` and ``estimation`` (models and
algorithms), ``systems`` and ``view`` (Drake blocks, the Meshcat scene), ``controllers`` (the
registry), ``scenario`` (the file format), ``simulation`` (the closed loop, flown), ``report``
(outputs, figures, replays), ``sweep``, ``cli``; plug-in authors import from
:mod:`slung_drake.plugin`.
"""

from slung_drake.params import (
    ControlConstraints,
    CostWeights,
    EnvironmentParams,
    LoadParams,
    ParameterError,
    VehicleParams,
)
from slung_drake.physics.dynamics import PredictionModel

__all__ = [
    "ControlConstraints",
    "CostWeights",
    "EnvironmentParams",
    "LoadParams",
    "ParameterError",
    "VehicleParams",
    "PredictionModel",
]
__version__ = "0.1.0"
