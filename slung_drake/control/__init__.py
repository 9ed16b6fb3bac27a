"""Control algorithms, free of Drake systems: what the controller blocks compute with.

What lives here: the references and their flat outputs (:mod:`.reference`: hover, waypoints,
load circle, figure-eight; the preview grid), the differential-flatness map of the load's
trajectory (:mod:`.flatness`), control allocation for the mixer (:mod:`.allocation`:
priority, airmode, clip), the adaptation rule for identified load parameters
(:mod:`.adaptation`), the offset-free target correction (:mod:`.offset_free`) and the NMPC's
optimal control problem and solvers (:mod:`.nmpc`). The blocks that use them are in
:mod:`slung_drake.systems`; the registry that builds those blocks is
:mod:`slung_drake.controllers`.

May import: :mod:`slung_drake.physics` and the layers below it; never
:mod:`slung_drake.estimation` (an independent sibling) nor anything above.
"""
