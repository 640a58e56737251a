"""cybership-harness: a MuJoCo physics-backed validation harness for multi-vessel controllers.

One package per responsibility, lowest first; each imports only those before it (``tests/test_architecture.py``
enforces it, and ``docs/architecture.md`` draws it):

* :mod:`harness.resources`, :mod:`harness.files`: where the package's data is; writing files atomically;
* :mod:`harness.truth`: the truth model, the physics a controller is tested against;
* :mod:`harness.judge`: the verdicts, on what the harness measured;
* :mod:`harness.scenarios`: scenario files, the field table, the controller registry, the target;
* :mod:`harness.loop`: the closed loop, the controller under test driving the fleet;
* :mod:`harness.outputs`: what a run leaves behind, and reading it back;
* :mod:`harness.campaigns`: many runs on Dask, falsification, the convergence study;
* :mod:`harness.cli`: the ``cybership-harness`` command.

The code under test is the top-level package ``controllers``; its interface, :mod:`controllers.base`, is the only
part of it the harness imports.

``harness.load_run`` and ``harness.load_campaign`` are :func:`harness.outputs.results.load_run` and
:func:`harness.outputs.results.load_campaign`.
"""

__version__ = "0.2.0"
__all__ = ["load_run", "load_campaign"]


def __getattr__(name: str):
    """``harness.load_run`` and ``harness.load_campaign``, imported when first used (``import harness`` stays
    light)."""
    if name in __all__:
        from harness.outputs import results

        return getattr(results, name)
    raise AttributeError(f"module 'harness' has no attribute {name!r}")
