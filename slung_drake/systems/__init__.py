"""Drake ``LeafSystem`` blocks, one module per physical or control element."""

from slung_drake.systems.prediction_plant import (
    SlungLoadPredictionPlant,
    SlungLoadPredictionPlant_,
)
from slung_drake.systems.lqr import LqrController, design_lqr

__all__ = [
    "SlungLoadPredictionPlant",
    "SlungLoadPredictionPlant_",
    "LqrController",
    "design_lqr",
]
