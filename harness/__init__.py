"""cybership-harness: a MuJoCo physics-backed validation harness for multi-vessel controllers.

Modules: :mod:`harness.params` (the truth model's parameter table), :mod:`harness.fleet` (MJCF builder),
:mod:`harness.hydrodynamics` (the eq. (2) terms MuJoCo lacks), :mod:`harness.disturbances`,
:mod:`harness.scenario` (TOML schema and validation), :mod:`harness.runner` and :mod:`harness.cli`.
"""

__version__ = "0.1.0"
