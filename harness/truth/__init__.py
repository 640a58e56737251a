"""The truth model: the physics a controller is tested against.

CyberShip II's parameter table (:mod:`~harness.truth.params`, the only place a physical constant is written), the
MJCF fleet builder (:mod:`~harness.truth.fleet`), the hydrodynamics MuJoCo lacks, applied by a callback
(:mod:`~harness.truth.hydrodynamics`, compiled in :mod:`~harness.truth.native` with its registry declared in
:mod:`~harness.truth.native_layout`), eq. (1)'s rotation (:mod:`~harness.truth.kinematics`), the thrusters and
rudders and their allocation (:mod:`~harness.truth.thrusters`, :mod:`~harness.truth.allocation`), the water
(:mod:`~harness.truth.disturbances`, :mod:`~harness.truth.waves`), the geometry of a fleet's positions
(:mod:`~harness.truth.geometry`, with its compiled cell list :mod:`~harness.truth.cells`) and the :class:`~harness.truth.physics.Simulation` that owns one fleet in MuJoCo.

It knows nothing of controllers, verdicts or scenarios files: a change to how the water or the ship behaves belongs
here, and nowhere else.
"""
