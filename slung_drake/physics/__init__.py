"""The physics: the models every block and controller computes with, free of Drake systems.

What lives here: the controllers' coupled prediction model and the load's geometry
(:mod:`.dynamics`), its batched Jacobians and RK4 sensitivities (:mod:`.jacobians`, shared by
the NMPC and the estimator), the rotor aerodynamics and blade flapping (:mod:`.rotor`), drag
(:mod:`.aero`), the hybrid cable's geometry, snap and views (:mod:`.cable`), the frames: ZYX
Euler angles, body-axis rotation and the specific force (:mod:`.frames`), and the models'
envelope and the errors raised outside it (:mod:`.envelope`); a team's cables and payload
(:mod:`.team`), the team's prediction model (:mod:`.team_model`) and its compiled batched
kernels with exact RK4 sensitivities for a team NMPC (:mod:`.team_kernels`); the signed
clearance of bodies and cables to obstacles and the ground (:mod:`.clearance`). Frames, units
and signs: docs/model.md#frames-units-and-signs (inertial z down, thrust negative, SI).

May import: :mod:`slung_drake.params`, :mod:`slung_drake.layouts`,
:mod:`slung_drake.loop_linalg` (the layers below; ``pyproject.toml``'s import-linter contract,
docs/architecture.md).
"""
