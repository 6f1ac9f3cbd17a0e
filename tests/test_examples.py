"""The scripts in examples/ run as a user runs them (a fresh process each, short settings) and print what they
say they print."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _run(name, *args, timeout=600):
    r = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                       timeout=timeout, env={**__import__("os").environ, "MUJOCO_GL": "egl"})
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def test_fly_your_own_wing_prints_each_cycles_lift_below_the_quasi_steady_one():
    out = _run("fly_your_own_wing.py", "--cycles", "3", "--steps-per-cycle", "120")
    rows = [tuple(map(float, line.split())) for line in out.splitlines()[1:]]
    assert [int(r[0]) for r in rows] == [1, 2, 3]
    for _, lift, qs in rows:  # the wakes lower the lift (the paper, Section 9.1)
        assert 0.0 < lift < qs


def test_the_gymnasium_example_rolls_out_both_policies():
    pytest.importorskip("gymnasium")
    out = _run("hover_gymnasium.py", "--episodes", "1", "--seconds", "0.3")
    rows = [m.groups() for m in (re.match(r"(trim command|random actions)\s+(\d+)\s+(-?[\d.]+)\s+(\d+)\s", line)
                                 for line in out.splitlines()) if m]
    assert [r[0] for r in rows] == ["trim command", "random actions"], out
    for _, _, ret, steps in rows:  # every step's reward lies in [-effort_weight * 4, 1] = [-0.04, 1] on the robot
        assert 1 <= int(steps) <= 21 and -0.04 * int(steps) <= float(ret) <= int(steps), out


def test_tune_and_record_writes_a_scenario_and_a_recording(tmp_path):
    out = _run("tune_and_record.py", "--generations", "1", "--population", "2", "--seconds", "0.3",
               "--verify-seconds", "0.5", "--fly-seconds", "0.3", "--out-dir", str(tmp_path))
    assert "cost over 0.3 s" in out and "(verified over 0.5 s " in out and (tmp_path / "tilt_tuned.toml").is_file()
    assert (tmp_path / "tilt_tuned.rrd").stat().st_size > 10_000


def test_the_stable_baselines3_example_trains_and_evaluates_each_policy():
    pytest.importorskip("stable_baselines3")  # the rl extra (PyTorch): not part of the test install
    out = _run("learn_hover_sb3.py", "--timesteps", "64", "--seconds", "0.3", "--episodes", "1")
    rows = [m.groups() for m in (re.match(r"(trim command|random residuals|PPO, untrained|PPO, 64 steps)\s+"
                                          r"(-?[\d.]+)\s+([\d.]+)$", line) for line in out.splitlines()) if m]
    assert [r[0] for r in rows] == ["trim command", "random residuals", "PPO, untrained", "PPO, 64 steps"], out
    assert "up to 0.3 s, 21 actions" in out
    for _, ret, length in rows:  # at most 21 actions in 0.3 s, each reward in (-0.01 * 4, 1] (the task's effort)
        assert 1 <= float(length) <= 21 and -0.04 * float(length) <= float(ret) <= float(length), out
