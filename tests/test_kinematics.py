"""R(psi) of eq. (1), one helper in each package, against the rotation matrix written out."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import controllers.base as controller_side
import harness.truth.kinematics as harness_side

finite = st.floats(-1e3, 1e3, allow_nan=False)


@pytest.mark.parametrize("side", [harness_side, controller_side], ids=["harness", "controllers"])
@settings(max_examples=100, deadline=None)
@given(psi=arrays(float, 5, elements=st.floats(-20, 20)), v=arrays(float, (5, 3), elements=finite))
def test_to_earth_is_R_and_to_body_its_transpose(side, psi, v):
    R = np.array([[[np.cos(p), -np.sin(p), 0.0], [np.sin(p), np.cos(p), 0.0], [0.0, 0.0, 1.0]] for p in psi])
    c, s = np.cos(psi), np.sin(psi)
    np.testing.assert_allclose(side.to_earth(c, s, v), np.einsum("nij,nj->ni", R, v), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(side.to_body(c, s, v), np.einsum("nji,nj->ni", R, v), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(side.to_body(c, s, side.to_earth(c, s, v)), v, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(side.to_earth(c, s, v[:, :2]), side.to_earth(c, s, v)[:, :2])  # 2-vectors too
