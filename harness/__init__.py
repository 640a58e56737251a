"""cybership-harness: a MuJoCo physics-backed validation harness for multi-vessel controllers.

Its rooms (the README's Layout table has them all):

* the truth model: :mod:`harness.truth.params` (the parameter table), :mod:`harness.truth.fleet` (MJCF builder),
  :mod:`harness.truth.hydrodynamics` and :mod:`harness.truth.native` (the eq. (2) terms MuJoCo lacks), :mod:`harness.truth.kinematics`,
  :mod:`harness.truth.disturbances`, :mod:`harness.scenarios.target`; the physics: :mod:`harness.truth.physics`;
* scenarios: :mod:`harness.scenarios.schema` (the engine), :mod:`harness.scenarios.scenario` (the fields), :mod:`harness.scenarios.conditions`
  (the paper's conditions across fields);
* controllers: :mod:`harness.scenarios.registry`;
* the loop: :mod:`harness.loop.neighbours` (the information structure), :mod:`harness.truth.geometry`, :mod:`harness.loop.env` and
  :mod:`harness.loop.dm_env_adapter` (the fleet as an environment), :mod:`harness.loop.runner` (the closed loop);
* the judge: :mod:`harness.judge.verdicts`, :mod:`harness.loop.conformance`;
* outputs: :mod:`harness.outputs.recording`, :mod:`harness.outputs.plots`, :mod:`harness.outputs.progress`; and :mod:`harness.cli`.
"""

__version__ = "0.1.0"
