"""Drake ``LeafSystem`` blocks, one module per physical or control element.

Physical blocks: :class:`QuadrotorPlant` (detailed X-4 Flyer), :class:`SlungLoad` (the load
coupled by the cable force), :class:`WindGust` (MIL-F-8785C discrete gust) and the
controllers' model :class:`SlungLoadPredictionPlant`. Control blocks: :class:`LqrController`,
:class:`NmpcController`, :class:`GeometricController`, :class:`AttitudeController`,
:class:`ControlMixer`, and
:class:`StateMeasurement` (perfect state feedback). Estimation: :class:`Sensors` (noisy
sampled measurements) and :class:`SlungLoadEstimator` (EKF with a disturbance estimate).
Wiring: :mod:`slung_drake.simulation.wiring`.
Their parameter sets (``VehicleParams``, ``GustParams``, ``LowLevelSettings``, ...) are in
:mod:`slung_drake.params`.

Every block takes parameter sets and models, never a :class:`~slung_drake.params.scenario.Scenario`
(the registry's factories in :mod:`slung_drake.controllers` build them from one). May import:
:mod:`slung_drake.control`, :mod:`slung_drake.estimation`, :mod:`slung_drake.physics` and the
layers below; never :mod:`slung_drake.view` (an independent sibling) nor anything above.
"""

from slung_drake.systems.attitude import AttitudeController
from slung_drake.systems.cable_belief import CableBelief
from slung_drake.systems.estimator import SlungLoadEstimator
from slung_drake.systems.geometric import GeometricController
from slung_drake.systems.lqr import (
    AdaptiveLqrController,
    LqrController,
    LqrController_,
    LqrDesign,
    design_lqr,
)
from slung_drake.systems.measurement import StateMeasurement
from slung_drake.systems.mixer import ControlMixer
from slung_drake.systems.nmpc import NmpcController
from slung_drake.systems.prediction_plant import (
    SlungLoadPredictionPlant,
    SlungLoadPredictionPlant_,
)
from slung_drake.systems.quadrotor import QuadrotorPlant
from slung_drake.systems.sensors import Sensors
from slung_drake.systems.slung_load import CableMode, SlungLoad
from slung_drake.systems.wind_gust import WindGust, gust_wind

__all__ = [
    "AdaptiveLqrController",
    "AttitudeController",
    "CableBelief",
    "CableMode",
    "GeometricController",
    "ControlMixer",
    "LqrController",
    "LqrController_",
    "LqrDesign",
    "NmpcController",
    "QuadrotorPlant",
    "Sensors",
    "SlungLoad",
    "SlungLoadEstimator",
    "SlungLoadPredictionPlant",
    "SlungLoadPredictionPlant_",
    "StateMeasurement",
    "WindGust",
    "design_lqr",
    "gust_wind",
]
