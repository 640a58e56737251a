"""Outputs: what a run leaves behind, and reading it back.

A run folder's files (:mod:`~harness.outputs.run_folder`), the rerun recording and its blueprint
(:mod:`~harness.outputs.recording`), figures (:mod:`~harness.outputs.plots`),
JUnit XML (:mod:`~harness.outputs.junit`), progress on the terminal (:mod:`~harness.outputs.progress`), and
:func:`~harness.outputs.results.load_run` / :func:`~harness.outputs.results.load_campaign`, which read run and
campaign folders back (:mod:`~harness.outputs.results`).
"""
