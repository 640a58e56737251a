"""Controllers under test. They see one observation per vessel and return body-frame forces.

Nothing here imports ``mujoco`` or ``harness``: a test checks it.
"""
