"""The judge: verdicts on what the harness measured, each with a signed margin.

:mod:`~harness.judge.verdicts` holds the claims of Theorem 1 (no collision, connectivity, region tracking,
boundedness) and :mod:`~harness.judge.measures` what is measured of each control step. The judge rests on the states
the truth model reports; it imports nothing of the code under test (``controllers/``, not even its interface), and
a test checks it. A new claim, or a change to how one is judged, belongs here.
"""
