"""State estimation and identification, free of Drake systems (docs/estimation.md).

What lives here: the extended Kalman filter's prediction and correction kernels with the
disturbance and load-parameter augmentation (:mod:`.kalman`) and the filter-independent
identifiability analysis (Fisher information of a hover and a swing, :mod:`.identifiability`).
The blocks that use them (:class:`~slung_drake.systems.Sensors`,
:class:`~slung_drake.systems.SlungLoadEstimator`) are in :mod:`slung_drake.systems`.

May import: :mod:`slung_drake.physics` and the layers below it; never
:mod:`slung_drake.control` (an independent sibling) nor anything above.
"""
