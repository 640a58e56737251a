"""Progress of a long run and of a campaign: a redrawn line on a terminal, a line at intervals elsewhere, with honest
arithmetic."""

from __future__ import annotations

import io
import os
import subprocess
import sys
from types import SimpleNamespace

from harness.outputs.progress import CampaignProgress, Progress


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class Terminal(io.StringIO):
    def isatty(self):
        return True


def _steps(progress, clock, times, wall_per_step):
    for k, t in enumerate(times):
        progress.on_step(SimpleNamespace(t=t, final=k == len(times) - 1))
        clock.now += wall_per_step


def test_the_line_gives_simulated_time_real_time_factor_and_eta():
    p = Progress(120.0, stream=io.StringIO())
    assert p.line(30.0, 10.0) == "t = 30.0 / 120 s (25 %)  3.0x real time  ETA 30 s"
    assert p.line(60.0, 300.0) == "t = 60.0 / 120 s (50 %)  0.2x real time  ETA 5 min 00 s"
    assert p.line(0.0, 0.0) == "t = 0.0 / 120 s (0 %)"


def test_without_a_terminal_it_prints_a_line_at_intervals_and_leaves_the_end_to_the_summary():
    clock, out = Clock(), io.StringIO()
    p = Progress(10.0, stream=out, interval=10.0, clock=clock)
    _steps(p, clock, [0.01 * k for k in range(1001)], 0.125)  # 125 s of wall time for 10 s simulated
    lines = out.getvalue().splitlines()
    assert len(lines) == 12, lines  # at 10, 20, ..., 120 s of wall time; the final step prints nothing
    assert lines[0] == "t = 0.8 / 10 s (8 %)  0.1x real time  ETA 1 min 55 s"  # 0.08x: 9.2 s left take 115 s
    assert "\r" not in out.getvalue()


def test_on_a_terminal_it_redraws_one_line_and_clears_it_at_the_end():
    clock, out = Clock(), Terminal()
    p = Progress(1.0, stream=out, refresh=0.25, clock=clock)
    _steps(p, clock, [0.01 * k for k in range(101)], 1 / 64)
    text = out.getvalue()
    assert "\n" not in text and text.count("\r\033[K") >= 4
    assert text.endswith("\r\033[K")  # cleared: the run's own output starts on a clean line


def test_a_run_without_a_terminal_prints_no_glfw_warning_and_no_progress_noise(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
    result = subprocess.run([sys.executable, "-m", "harness.cli", "run", "turning", "--duration", "1", "--out",
                             str(tmp_path / "r"), "--no-recording"], capture_output=True, text=True, env=env, timeout=300)
    assert result.returncode == 0, result.stderr
    assert result.stderr == "", result.stderr  # no GLFW warning about DISPLAY, and a 1 s run needs no progress line


def test_a_campaigns_bar_gives_runs_done_failures_and_eta_at_the_rate_so_far():
    clock = Clock()
    p = CampaignProgress(200, stream=io.StringIO(), clock=clock)
    p.done, p.failures = 50, 3
    assert p.line(100.0) == "[######..................]  50/200 runs  3 not passed  ETA 5 min 00 s"  # 2 s a run
    p.done = 0
    assert p.line(0.0) == "[........................]  0/200 runs  3 not passed"


def test_a_campaign_without_a_terminal_logs_a_line_at_intervals_and_the_last_one():
    clock, out = Clock(), io.StringIO()
    p = CampaignProgress(40, stream=out, interval=10.0, clock=clock)
    for k in range(40):  # a run every 3 s, every fifth one failing
        clock.now += 3.0
        p.update(passed=k % 5 != 0)
    lines = out.getvalue().splitlines()
    assert len(lines) == 10, lines  # at 12, 24, ..., 108 s (done 4, 8, ..., 36), then the last run (40) once
    assert lines[0] == "[##......................]  4/40 runs  1 not passed  ETA 1 min 48 s"
    assert lines[-1].startswith("[########################]  40/40 runs  8 not passed")
    assert "\r" not in out.getvalue()


def test_a_campaign_on_a_terminal_redraws_its_bar_and_keeps_notes_on_lines_of_their_own():
    clock, out = Clock(), Terminal()
    p = CampaignProgress(4, stream=out, refresh=0.25, clock=clock)
    for k in range(4):
        clock.now += 1.0
        p.update(passed=True)
        if k == 1:
            p.note("interrupted")
    text = out.getvalue()
    assert text.count("\n") == 1 and "\r\033[Kinterrupted\n" in text
    assert text.endswith("\r\033[K")  # the bar cleared at the end: the campaign's statistics follow
