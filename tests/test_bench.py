"""The benchmark in its quick mode: it runs, reports every figure the README's Speed section quotes, and
derives its ratios from its own samples (not how fast)."""

import json
import math
import statistics
import subprocess
import sys

import pytest

from flapsim import bench


def test_bench_quick_mode_runs_and_reports_every_figure():
    out = subprocess.run([sys.executable, "-m", "flapsim", "bench", "--quick", "--json"], capture_output=True,
                         text=True, timeout=600, check=True)
    r = json.loads(out.stdout)
    for key in ("bare_us_per_step", "aero_us_per_step", "fluid_us_per_step", "ratio", "fluid_ratio",
                "realtime_factor", "strips_per_wing", "aero_reference_us_per_step"):
        assert key in r and math.isfinite(r[key]) and r[key] > 0, key
    assert r["quick"] is True
    per = r["samples_us_per_step"]
    assert r["ratio"] == pytest.approx(bench.paired_median(per["aero"], per["bare"]), rel=1e-12)
    assert r["fluid_ratio"] == pytest.approx(bench.paired_median(per["fluid"], per["bare"]), rel=1e-12)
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
    # the ratios are the medians of each repetition's case over the bare step of the same repetition (two
    # repetitions of two rounds in quick mode)
    assert nat["repeats"] == 2 and nat["rounds"] == 2
    per = nat["samples_us_per_step"]
    for case in ("native", "python", "fluid", "drive"):
        assert len(per[case]) == 2
        paired = statistics.median(c / b for c, b in zip(per[case], per["bare"], strict=True))
        assert nat[f"{case}_ratio" if case != "drive" else "drive_share"] == pytest.approx(paired, rel=1e-12), case
    thr = nat["samples_threads"]
    assert nat["thread_speedup_2"] == pytest.approx(statistics.median(b / a for a, b in zip(thr["1"], thr["2"])))
    assert set(nat["threads"]) == {"1", "2"}
    assert "hover" not in nat  # (the hover's wall times are not taken in quick mode)


def test_paired_median_divides_each_repetition_by_its_own_bare_step():
    """Where the machine's speed drifts between repetitions the paired median and the ratio of the medians
    differ: bare 1, 2, 1 us and case 3, 6, 4 us are x3 in every repetition but the last (x4)."""
    bare, case = [1.0, 2.0, 1.0], [3.0, 6.0, 4.0]
    assert bench.paired_median(case, bare) == 3.0
    assert statistics.median(case) / statistics.median(bare) == 4.0
    with pytest.raises(ValueError):
        bench.paired_median([1.0, 2.0], [1.0])  # (unpaired samples are an error, not a shorter median)
