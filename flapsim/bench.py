"""``flapsim bench``: what the aerodynamics cost, measured side by side in one run.

Every figure is the median over ``--repeats`` interleaved repetitions, so that
the machine's load affects the compared runs alike.  Printed:

* the Robofly servo loop without aerodynamics and the Robofly run with flapsim,
  per step, and their ratio;
* the core alone (``WingAero.step``) per step for 10, 20 and 40 strips;
* the 4-cycle Robofly run's wall time against its simulated time;
* the same run with a Rerun recording of every step, and the recording's
  share of the simulation's wall time (the goal: under 25 %).
"""

from __future__ import annotations

import statistics
import time

import mujoco

__all__ = ["main", "measure"]


def _bare(model, steps):
    """The Robofly servo loop without aerodynamics: pattern, controls, mj_step."""
    from . import robofly

    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    pat, drive = robofly.pattern(), robofly.servos(model)
    t0 = time.perf_counter()
    for _ in range(steps):
        drive.apply(d, pat(d.time))
        mujoco.mj_step(model, d)
    return (time.perf_counter() - t0) / steps


def _core(n_strips, steps):
    import math

    from . import Planform, StripKinematics, Wing, WingAero

    wing = Wing.from_planform(Planform.drosophila(R=0.25), n_strips, r_inactive=0.06)
    aero = WingAero(wing, rho=880.0)
    st = aero.initial_state()
    f, dt = 0.168, 0.006
    w = 2 * math.pi * f
    kins = [StripKinematics.from_angles(
        wing, theta=-1.4 * math.sin(w * i * dt), theta_dot=-1.4 * w * math.cos(w * i * dt),
        theta_ddot=1.4 * w * w * math.sin(w * i * dt), beta=math.pi / 2 - 0.8 * math.cos(w * i * dt),
        beta_dot=0.8 * w * math.sin(w * i * dt), beta_ddot=0.8 * w * w * math.cos(w * i * dt)) for i in range(steps)]
    t0 = time.perf_counter()
    for k in kins:
        aero.step(st, k, dt)
    return (time.perf_counter() - t0) / steps


def measure(repeats: int = 5, steps: int = 2000) -> dict:
    from . import robofly
    from .paths import model_path

    xml = model_path(robofly.ROBOFLY).read_text()
    model = mujoco.MjModel.from_xml_string(xml)
    import tempfile
    from pathlib import Path

    samples: dict[str, list[float]] = {k: [] for k in ("bare", "flapsim", "core10", "core20", "core40", "robofly",
                                                        "recorded", "share")}
    tmp = Path(tempfile.mkdtemp(prefix="flapsim-bench-"))
    for _ in range(repeats):  # interleaved: each repetition measures everything once
        samples["bare"].append(_bare(model, steps))
        for n in (10, 20, 40):
            samples[f"core{n}"].append(_core(n, steps))
        r = robofly.run()
        samples["robofly"].append(r.wall_s)
        samples["flapsim"].append(r.wall_s / r.steps)
        rec = robofly.run(rrd=tmp / "bench.rrd")
        samples["recorded"].append(rec.wall_s)
        samples["share"].append(rec.recorder_s / (rec.wall_s - rec.recorder_s))
    med = {k: statistics.median(v) for k, v in samples.items()}
    med["sim_s"] = 4 / robofly.FREQUENCY_HZ
    med["repeats"] = repeats
    return med


def main(args) -> int:
    med = measure(repeats=max(1, int(args.repeats)))
    us = 1e6
    print(f"medians of {med['repeats']} interleaved repetitions")
    print(f"Robofly servo loop, no aero:   {med['bare'] * us:8.1f} us/step")
    print(f"Robofly with flapsim (20 str): {med['flapsim'] * us:8.1f} us/step   ratio {med['flapsim'] / med['bare']:.1f}x "
          "(includes recording every component's lift and drag)")
    for n in (10, 20, 40):
        print(f"core WingAero.step, {n:2d} strips: {med[f'core{n}'] * us:8.1f} us/step   "
              f"ratio {med[f'core{n}'] / med['core20']:.2f}x 20 strips")
    print(f"Robofly 4-cycle run: {med['robofly']:.2f} s wall for {med['sim_s']:.1f} s simulated "
          f"({med['sim_s'] / med['robofly']:.0f}x real time)")
    print(f"  with a Rerun recording of every step: {med['recorded']:.2f} s "
          f"(ratio {med['recorded'] / med['robofly']:.2f}x); logging {100 * med['share']:.0f} % of the "
          "simulation's wall time (goal < 25 %)")
    return 0
