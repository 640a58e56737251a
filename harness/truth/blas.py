"""numba's start-up without scipy.linalg's package import (issue 27's warm run).

When numba's CPU target first loads (at the first compiled function a process calls or loads from the cache), it
checks that a BLAS is there: ``numba.np.arraymath`` imports ``scipy.linalg.cython_blas``. Python imports a module's
package first, so that check runs ``scipy/linalg/__init__.py``: all of scipy.linalg and scipy's array-API layer,
0.4 s of a 3 s run. None of the harness's kernels uses BLAS.

:func:`preload` loads the ``cython_blas`` extension module alone, under its own name, before numba looks for it:
numba's check passes, a kernel that does use BLAS (a plugin's ``np.dot``) finds it as numba always does (by that
module's ``__pyx_capi__``), and ``import scipy.linalg`` later works as usual. The one difference: until scipy.linalg
itself is imported, ``scipy.linalg.cython_blas`` is reachable only by importing it by that name (``import
scipy.linalg.cython_blas``, ``from scipy.linalg import cython_blas``), not as an attribute of the package.

``tests/test_kernels.py`` checks that a run in a fresh process does not import scipy.linalg, that numba sees BLAS,
and that a compiled ``np.dot`` and scipy.linalg afterwards give what they should.
"""

from __future__ import annotations

import sys

NAME = "scipy.linalg.cython_blas"


def preload() -> None:
    """Load ``scipy.linalg.cython_blas`` without its package, unless numba's target has loaded already, scipy.linalg
    is imported, or anything fails (numba then imports it its own way)."""
    if NAME in sys.modules or "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    try:
        import importlib.util
        from pathlib import Path

        import scipy

        found = sorted((Path(scipy.__file__).parent / "linalg").glob("cython_blas.*"))
        found = [f for f in found if f.suffix in (".so", ".pyd")]
        if len(found) != 1:
            return
        spec = importlib.util.spec_from_file_location(NAME, found[0])
        module = importlib.util.module_from_spec(spec)
        sys.modules[NAME] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[NAME]
            raise
    except Exception:  # noqa: BLE001 - numba's own import then runs, slower but the same
        return
