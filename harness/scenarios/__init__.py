"""Scenarios: a TOML file becomes a validated :class:`~harness.scenarios.scenario.Scenario`.

The schema engine (:mod:`~harness.scenarios.schema`, which knows nothing of ships), the table of every field
(:mod:`~harness.scenarios.fields`), the controller registry and the parameters each factory declares
(:mod:`~harness.scenarios.registry`), the paper's conditions across fields (:mod:`~harness.scenarios.conditions`),
the moving target (:mod:`~harness.scenarios.target`), and the scenario itself, its overrides and how a file is read
(:mod:`~harness.scenarios.scenario`). A new field, a new check of bad input, a new target path belong here.
"""
