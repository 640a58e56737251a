"""cybership-harness: a MuJoCo physics-backed validation harness for multi-vessel controllers.

Its rooms (the README's Layout table has them all):

* the truth model: :mod:`harness.params` (the parameter table), :mod:`harness.fleet` (MJCF builder),
  :mod:`harness.hydrodynamics` and :mod:`harness.native` (the eq. (2) terms MuJoCo lacks), :mod:`harness.kinematics`,
  :mod:`harness.disturbances`, :mod:`harness.target`; the physics: :mod:`harness.physics`;
* scenarios: :mod:`harness.schema` (the engine), :mod:`harness.scenario` (the fields), :mod:`harness.conditions`
  (the paper's conditions across fields);
* controllers: :mod:`harness.registry`;
* the loop: :mod:`harness.neighbours` (the information structure), :mod:`harness.geometry`, :mod:`harness.env` and
  :mod:`harness.dm_env_adapter` (the fleet as an environment), :mod:`harness.runner` (the closed loop);
* the judge: :mod:`harness.verdicts`, :mod:`harness.conformance`;
* outputs: :mod:`harness.recording`, :mod:`harness.plots`, :mod:`harness.progress`; and :mod:`harness.cli`.
"""

__version__ = "0.1.0"
