"""Every parameter set of slung_drake, validated on construction, with the paper's values.

Import them all from here: ``from slung_drake.params import VehicleParams, NmpcSettings``.
A set is a frozen dataclass whose fields declare their allowed range (or choices) and a
one-line description with the unit; a value outside it raises :class:`ParameterError` naming
the class, the field, the value and what is allowed. To write a new set, subclass
:class:`ParamSet` and declare its fields with :func:`ranged`, :func:`integer_field`,
:func:`choice_field` or :func:`flag_field`.

Why a package and not one file: the sets carry their sources and the reasons for their
defaults in their docstrings (Table 1, Table 4's unreadable exponents, the NMPC's measured
choices, the low-level loop), which one module would bury in some 800 lines. One module per
family keeps each readable on its own, and this file re-exports all of them, so no caller
needs to know which module holds which set:

* :mod:`.base` -- the machinery: :class:`ParamSet`, :class:`Range`, the field helpers,
  :class:`ParameterError`, :func:`checked_array`, :func:`checked_times`.
* :mod:`.physical` -- the world: :class:`EnvironmentParams`, :class:`VehicleParams`,
  :class:`LoadParams` and the controllers' belief about it, :class:`ModelBelief`, the
  rotors' :class:`FlappingLimits`, the wind :class:`GustParams`,
  and the :class:`InitialCondition` a flight starts from.
* :mod:`.control` -- the controllers: :data:`STATE_NAMES` / :data:`INPUT_NAMES`,
  :class:`ControlConstraints` (Table 1), :class:`CostWeights` (Table 4),
  :class:`LowLevelSettings` (attitude loop and mixer) and :class:`NmpcSettings`.
* :mod:`.estimation` -- what the vehicle measures and how it is estimated:
  :class:`SensorParams`, :class:`EstimatorParams` (docs/estimation.md).
* :mod:`.display` -- :class:`SceneStyle`, the Meshcat scene's sizes.
* :mod:`.team` -- a team carrying one payload: :class:`PayloadParams`, each vehicle's
  :class:`TeamMember` (its cable), :class:`TeamParams` (spread, spacing, tension bounds),
  :class:`TeamInitial`, :class:`TeamGains`, the cooperative team controller's gains
  (docs/controllers.md#teams), and :class:`TeamWeights`, the team LQR's weights.
* :mod:`.course` -- a course through clutter: :class:`ObstacleParams` (``[[obstacles]]``) and
  :class:`PlanParams` (``[plan]``).
* :mod:`.scenario` -- :class:`~slung_drake.params.scenario.Scenario`, one flight's sets
  together, and the specs of its ``[reference]`` table (read from files by
  :mod:`slung_drake.scenario`; imported from :mod:`.scenario`, not re-exported here).

Units are SI throughout (m, kg, s, N, rad). The inertial frame has z pointing down
(docs/model.md#frames-units-and-signs), so thrust and the thrust bounds are negative numbers.
May import: :mod:`slung_drake.layouts` only (the bottom layer, docs/architecture.md).
"""

from slung_drake.params.base import (
    NEGATIVE,
    NON_NEGATIVE,
    POSITIVE,
    ParameterError,
    ParamSet,
    Range,
    checked_array,
    checked_times,
    choice_field,
    flag_field,
    integer_field,
    ranged,
)
from slung_drake.params.control import (
    INPUT_NAMES,
    INTEGRATORS,
    MIXER_MODES,
    QP_SOLVERS,
    SOLVERS,
    STATE_NAMES,
    ControlConstraints,
    CostWeights,
    LowLevelSettings,
    NmpcSettings,
)
from slung_drake.params.course import OBSTACLE_KINDS, ObstacleParams, PlanParams
from slung_drake.params.display import SceneStyle
from slung_drake.params.estimation import EstimatorParams, SensorParams
from slung_drake.params.physical import (
    COORDINATE,
    DEFAULT_NOMINAL_AIRSPEED,
    DEFAULT_RISE_LENGTH,
    EnvironmentParams,
    FlappingLimits,
    GustParams,
    InitialCondition,
    LoadParams,
    ModelBelief,
    VehicleParams,
)
from slung_drake.params.team import (
    TENSION_SOLVERS,
    PayloadParams,
    TeamGains,
    TeamInitial,
    TeamMember,
    TeamParams,
    TeamWeights,
)

__all__ = [
    # machinery
    "ParameterError", "Range", "ParamSet", "POSITIVE", "NON_NEGATIVE", "NEGATIVE",
    "ranged", "choice_field", "integer_field", "flag_field", "checked_array", "checked_times",
    # the physical world
    "EnvironmentParams", "VehicleParams", "LoadParams", "ModelBelief", "FlappingLimits",
    "GustParams",
    "DEFAULT_RISE_LENGTH", "DEFAULT_NOMINAL_AIRSPEED", "InitialCondition", "COORDINATE",
    # the controllers
    "STATE_NAMES", "INPUT_NAMES", "ControlConstraints", "CostWeights", "MIXER_MODES",
    "LowLevelSettings", "SOLVERS", "INTEGRATORS", "QP_SOLVERS", "NmpcSettings",
    # sensors and estimator
    "SensorParams", "EstimatorParams",
    # the Meshcat scene
    "SceneStyle",
    # a team carrying one payload
    "PayloadParams", "TeamMember", "TeamParams", "TeamInitial", "TeamGains", "TENSION_SOLVERS",
    "TeamWeights",
    # a course through clutter
    "OBSTACLE_KINDS", "ObstacleParams", "PlanParams",
]
