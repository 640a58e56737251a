"""The closed loop: the controller under test driving the fleet, watched from outside.

The fleet as an environment (:class:`~harness.loop.env.FleetEnv`: physics behind observations, stepped with tau),
the information structure and imperfect links (:mod:`~harness.loop.neighbours`, :mod:`~harness.loop.observe`), the
controller made for a run (:mod:`~harness.loop.controller`) and its own diagnostics
(:mod:`~harness.loop.diagnostics`), the runner that decides when the loop stops (:mod:`~harness.loop.runner`), the
information-structure check that wraps a controller (:mod:`~harness.loop.conformance`) and the dm_env adapter
(:mod:`~harness.loop.dm_env_adapter`). How a step is taken, what a controller sees, belong here.
"""
