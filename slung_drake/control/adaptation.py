"""When an adaptive controller takes up the identified load (docs/estimation.md#adaptive-control).

An adaptive controller (``[estimator] adaptive = true``) reads the estimator's
``"load_parameters"`` (m [kg], l [m]) and redesigns what depends on them: the LQR its gain
(Drake's ``LinearQuadraticRegulator``, ~2.6 ms) and hover input, the NMPC its prediction
model, hover input, sphere bound, planned-thrust bound and Riccati terminal weight (~0.7 ms).
Doing that at every control step would cost more than the control itself and chase the
estimate's noise, so the adopted parameters change only when the estimate has moved from them
by more than ``tolerance`` (relative) and at most once per ``period`` [s]: the rule below.
The adopted values live in each controller's discrete state, so contexts stay independent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from slung_drake.params import EstimatorParams

__all__ = ["AdaptationRule"]


@dataclass(frozen=True)
class AdaptationRule:
    """Adopt an identified (m, l) when it moved by more than ``tolerance`` [-] relative to
    the adopted one, at most every ``period`` [s]."""

    period: float
    tolerance: float

    @classmethod
    def of(cls, params: EstimatorParams) -> AdaptationRule:
        """The rule ``[estimator]`` asks for (``adaptation_period``, ``adaptation_tolerance``)."""
        return cls(params.adaptation_period, params.adaptation_tolerance)

    def should_adopt(self, adopted: np.ndarray, estimate: np.ndarray, since: float) -> bool:
        """Whether to adopt ``estimate`` (2,) in place of ``adopted`` (2,), ``since`` [s]
        after the last adoption; never an estimate that is not finite and positive."""
        if since < self.period - 1e-9 or not np.all(np.isfinite(estimate) & (estimate > 0.0)):
            return False
        return bool(np.any(np.abs(estimate - adopted) > self.tolerance * np.abs(adopted)))
