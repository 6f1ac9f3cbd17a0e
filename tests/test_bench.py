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
    res = nat["resolution"]  # quick: the default (16, 10), the reference there, and one coarser case
    rows = {(c["strips"], c["remembered_strokes"]): c for c in res["cases"]}
    assert set(rows) == {(16, 10), bench.RESOLUTIONS[0]}
    assert rows[(16, 10)]["ratio"] == nat["native_ratio"] and rows[(16, 10)]["lift_change"] == 0.0
    coarse = rows[bench.RESOLUTIONS[0]]
    key = f"res{coarse['strips']}_{coarse['remembered_strokes']}"
    assert coarse["ratio"] == pytest.approx(bench.paired_median(per[key], per["bare"]), rel=1e-12)
    assert coarse["lift_change"] == pytest.approx(coarse["held_lift_n"] / res["reference"]["held_lift_n"] - 1, rel=1e-12)
    assert res["reference"]["held_lift_n"] > 0 and res["reference"]["held_power_w"] > 0
    text = bench.report_native(nat)  # the printed report reads the same keys
    assert "by resolution" in text and f"x{coarse['ratio']:.2f} bare" in text


def test_paired_median_divides_each_repetition_by_its_own_bare_step():
    """Where the machine's speed drifts between repetitions the paired median and the ratio of the medians
    differ: bare 1, 2, 1 us and case 3, 6, 4 us are x3 in every repetition but the last (x4)."""
    bare, case = [1.0, 2.0, 1.0], [3.0, 6.0, 4.0]
    assert bench.paired_median(case, bare) == 3.0
    assert statistics.median(case) / statistics.median(bare) == 4.0
    with pytest.raises(ValueError):
        bench.paired_median([1.0, 2.0], [1.0])  # (unpaired samples are an error, not a shorter median)


def test_held_loads_are_the_wings_vertical_force_and_power_summed_step_by_step():
    """held_loads reads the native step's running sums; the same held flight on the Python step, the wings'
    wrench and velocities read from MuJoCo after each step (mj_objectVelocity), gives the same mean lift and
    aerodynamic power."""
    import mujoco
    import numpy as np

    from flapsim.hover.vehicle import flap_held

    lift, power = bench.held_loads(16, 10, settle=2, beats=2)
    v = bench._robot("python")
    m, d = v.model, v.data
    f, h = v.pattern.frequency, m.opt.timestep
    per_beat = int(round(1 / f / h))
    flap_held(v.step, d, 2 * per_beat)
    bodies = [w.body for w in v.aero.wings]
    sums = [0.0, 0.0]

    def step():
        v.step()
        vel = np.zeros(6)
        for b in bodies:
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)  # (angular, linear) at the COM
            F = d.xfrc_applied[b]
            sums[0] += F[2] * h
            sums[1] -= (F[:3] @ vel[3:] + F[3:] @ vel[:3]) * h

    flap_held(step, d, 2 * per_beat)
    span = 2 * per_beat * h
    assert lift == pytest.approx(sums[0] / span, rel=1e-9)
    assert power == pytest.approx(sums[1] / span, rel=1e-9)
    assert lift > 0.05 and power > 0.1  # (a hovering robot's: about its weight, 0.12 N, and 1 W)
