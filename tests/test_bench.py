"""The benchmark in its quick mode: it runs and reports every figure the README quotes (not how fast)."""

import json
import math
import statistics
import subprocess
import sys

import pytest


def test_bench_quick_mode_runs_and_reports_every_figure():
    out = subprocess.run([sys.executable, "-m", "flapsim", "bench", "--quick", "--json"], capture_output=True,
                         text=True, timeout=600, check=True)
    r = json.loads(out.stdout)
    for key in ("bare_us_per_step", "aero_us_per_step", "fluid_us_per_step", "ratio", "fluid_ratio",
                "realtime_factor", "strips_per_wing", "aero_reference_us_per_step"):
        assert key in r and math.isfinite(r[key]) and r[key] > 0, key
    assert r["quick"] is True
    assert r["ratio"] == pytest.approx(r["aero_us_per_step"] / r["bare_us_per_step"], rel=1e-12)
    assert set(r["aero_us_per_step_by_strips"]) == {"4", "8", "16", "32"}
    assert set(r["aero_us_per_step_by_remembered_strokes"]) == {"1", "2", "5", "10", "20"}
    assert r["parallel"]["processes"] == 2 and r["parallel"]["slowdown"] > 0
    assert r["robofly"]["wall_s"] > 0
    assert "bench: repetition 1/1" in out.stderr  # progress goes to stderr, the JSON alone to stdout
    nat = r["native"]  # the robot on the native step against MuJoCo's own C loop
    for key in ("bare_us_per_step", "native_us_per_step", "native_fixed_us_per_step", "python_us_per_step",
                "fluid_us_per_step", "native_ratio", "python_ratio", "fluid_ratio", "thread_speedup_2",
                "drive_us_per_step", "drive_share"):
        assert key in nat and math.isfinite(nat[key]) and nat[key] > 0, key
    # the ratios are the medians of each repetition's case over the bare step timed just before it
    per = nat["samples_us_per_step"]
    for case in ("native", "python", "fluid"):
        paired = statistics.median(c / b for c, b in zip(per[case], per["bare"], strict=True))
        assert nat[f"{case}_ratio"] == pytest.approx(paired, rel=1e-12), case
    assert nat["native_ratio_range"][0] <= nat["native_ratio"] <= nat["native_ratio_range"][1]
    assert nat["drive_share"] == pytest.approx(nat["drive_us_per_step"] / nat["bare_us_per_step"], rel=1e-12)
    assert set(nat["threads"]) == {"1", "2"}
