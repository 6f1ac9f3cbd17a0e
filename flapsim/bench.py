"""``flapsim bench``: what the aerodynamics cost next to MuJoCo's own step, measured side by side.

First part (:func:`measure_native`): the robot, the default vehicle, on the native step, every case
``mj_step(m, d, nstep)`` in MuJoCo's own C loop against the bare step (no aerodynamics, fixed voltages) timed
in the same repetition; the same at coarser resolutions (:data:`RESOLUTIONS`), with what each changes in the
held body's mean lift and aerodynamic power (:func:`held_loads`); threads; and the wall time of
``flapsim hover``.

Second part (:func:`measure`): the idealised actuated vehicle, whose wingbeat pattern and servos run in
Python, at 0.1 ms and 16 strips per wing, with the same Python drive in every case:

* **A** ``bare``: MuJoCo stepping the vehicle, no aerodynamics;
* **B** ``aero``: the same with flapsim's full indicial-Polhamus model, every
  component on (the compiled backend);
* **C** ``fluid``: the same with MuJoCo's built-in ellipsoid fluid model on
  the wings instead (and its inertia-box model on the torso);
* ``aero_reference``: B with the numpy reference backend (what the compiled
  path saves).

Every case is warmed up first (past ``warm_strokes`` strokes, so that the
secondary wake holds all its remembered filaments), then the cases run
interleaved (A B C A B C ...) ``repeats`` times and the medians are printed,
so that the load of this shared machine affects them alike.  Also measured: how
B grows with strips per wing (4, 8, 16, 32) and with remembered wake strokes,
two independent B runs in two processes against one alone, the 4-cycle Robofly
case, and the share of a Rerun recording in a Robofly run.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import statistics
import tempfile
import time
from pathlib import Path

__all__ = ["main", "measure"]

STRIPS = (4, 8, 16, 32)
#: Rounds per repetition of the native cases (each times a case over its steps / NATIVE_ROUNDS, in turn).
NATIVE_ROUNDS = 10
REMEMBERED = (1, 2, 5, 10, 20)


def _vehicle(aerodynamics="flapsim", *, strips=None, remembered=None, backend="compiled"):
    from .aero import AeroConfig
    from .hover.vehicle import Hummingbird

    cfg = None if remembered is None else AeroConfig(remembered_strokes=remembered)
    return Hummingbird("actuated", aerodynamics=aerodynamics, strips=strips, config=cfg, backend=backend)


def _steps_per_stroke(v) -> int:
    from .hover.wingbeat import WingbeatCommand

    return int(round(0.5 / WingbeatCommand().frequency / v.model.opt.timestep))


def _time_case(v, steps: int, warm: int) -> float:
    """Seconds per step of ``v.step()`` (drive + MuJoCo + aerodynamics) after ``warm`` untimed steps."""
    from .hover.wingbeat import WingbeatCommand

    v.reset(WingbeatCommand(), position=(0.0, 0.0, 1.0))  # high enough not to reach the floor
    for _ in range(warm):
        v.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        v.step()
    return (time.perf_counter() - t0) / steps


def _worker(steps, warm, barrier, queue):
    v = _vehicle()
    _time_case(v, 50, 10)  # compile / load the kernels before the others wait
    barrier.wait()
    queue.put(_time_case(v, steps, warm))


def _parallel(steps: int, warm: int, n: int) -> float:
    """Median seconds per step of B in ``n`` processes running at once (spawned, so nothing is shared)."""
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(n), ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(steps, warm, barrier, queue)) for _ in range(n)]
    for p in procs:
        p.start()
    out = [queue.get(timeout=600) for _ in procs]
    for p in procs:
        p.join()
    return statistics.median(out)


#: (strips per wing, remembered strokes) of the native resolution cases besides the default (16, 10): what a
#: coarser model saves per step, and what it changes (:func:`held_loads`, against :data:`REFERENCE_RESOLUTION`).
RESOLUTIONS = ((16, 5), (8, 10), (8, 5))
#: The finest resolution, the reference of the resolution cases' held-body loads (not timed).
REFERENCE_RESOLUTION = (32, 20)
#: The robot's command in every native case: near its hover trim (amplitude V, bias V).
ROBOT_COMMAND = {"amplitude": 8.8, "bias": 0.03}


def _robot(kind: str, strips: int | None = None, remembered: int | None = None):
    """The robot (the default vehicle) for the native-step cases, flapping on its trim-like command; ``strips``
    per wing and ``remembered`` strokes of wake (None: the model's, 16 and 10)."""
    import mujoco

    from .aero import AeroConfig
    from .hover.drive import VoltageCommand, waveform
    from .hover.vehicle import Hummingbird

    aero = {"bare": "none", "fluid": "mujoco-fluid"}.get(kind, "flapsim")
    cfg = None if remembered is None else AeroConfig(remembered_strokes=remembered)
    v = Hummingbird("robot", aerodynamics=aero, engine="python" if kind in ("python", "bare", "fluid") else "native",
                    strips=strips, config=cfg)
    cmd = VoltageCommand(**ROBOT_COMMAND)
    v.reset(cmd, position=(0.0, 0.0, 1.0))
    if kind in ("bare", "fluid", "native_fixed"):  # fixed controls: MuJoCo's own loop with nothing of flapsim's
        v.data.ctrl[v._motors] = waveform(cmd, 0.0)
        if v.native is not None:  # the plugin's drive off: the aerodynamics alone
            from .coupling.native import S

            v.native.state(v.data)[S["drive"]] = 0.0
    mujoco.mj_forward(v.model, v.data)
    return v


def held_loads(strips: int, remembered: int, *, settle: int = 30, beats: int = 30) -> tuple[float, float]:
    """The robot's mean vertical aerodynamic force (N) and aerodynamic power (W, what the wings give the air)
    over ``beats`` wingbeats at :data:`ROBOT_COMMAND`, its body held upright, after ``settle`` wingbeats (the
    wake then holds every remembered stroke); ``strips`` per wing, ``remembered`` strokes of wake.  From the
    native step's running sums (its vertical impulse and its work)."""
    from .coupling.native import S

    v = _robot("native", strips, remembered)
    f = v.pattern.frequency
    v.hold(settle, f)
    st = v.native.state(v.data)
    lift0, work0, t0 = st[S["lift_impulse"]], st[S["work"]], float(v.data.time)
    v.hold(beats, f)
    span = float(v.data.time) - t0
    return float(st[S["lift_impulse"]] - lift0) / span, -float(st[S["work"]] - work0) / span


def _time_native(v, steps: int) -> float:
    """Seconds per step of ``mj_step(m, d, nstep=steps)`` (MuJoCo's C loop; the native step inside, if any)."""
    import mujoco

    t0 = time.perf_counter()
    mujoco.mj_step(v.model, v.data, nstep=steps)
    return (time.perf_counter() - t0) / steps


def _time_python(v, steps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(steps):
        v.step()
    return (time.perf_counter() - t0) / steps


_DRIVE_LOOP = []


def _time_drive(steps: int) -> float:
    """Seconds per step of the native step's drive alone (:func:`flapsim.coupling.native.drive_step`: both
    motors' voltage waveform at the step's time), in a compiled loop: the drive's share without the wing motion
    it causes (which the drive-off case cannot separate)."""
    import numba
    import numpy as np

    from .coupling.native import NS, S, drive_step

    if not _DRIVE_LOOP:
        @numba.njit(nogil=True)
        def loop(st, ctrl, n, h):
            acc = 0.0
            for i in range(n):
                drive_step(st, ctrl, 0, 1, 18.0, i * h)
                acc += ctrl[0] - ctrl[1]
            return acc

        _DRIVE_LOOP.append(loop)
    loop = _DRIVE_LOOP[0]
    st = np.zeros(NS)
    st[S["frequency"]], st[S["amplitude"]], st[S["bias"]], st[S["split_cycle"]] = 34.0, 8.8, 0.03, 0.02
    ctrl = np.zeros(2)
    n = 100 * steps  # (a step's drive takes nanoseconds: many, for the clock's resolution)
    loop(st, ctrl, 10, 1e-4)
    t0 = time.perf_counter()
    loop(st, ctrl, n, 1e-4)
    return (time.perf_counter() - t0) / n


def paired_median(cases, bare) -> float:
    """The median over repetitions of ``cases[i] / bare[i]``: each case against the bare step of its own
    repetition.  On a shared machine whose speed drifts between repetitions this is steadier than
    ``median(cases) / median(bare)``, which can divide a slow repetition's case by a fast one's bare step."""
    return statistics.median(c / b for c, b in zip(cases, bare, strict=True))


class _Threads:
    """``nsim`` native robots of one model and a started pool of threads for each thread count: ``rate(nt,
    steps)`` is vehicle-steps per second of all of them flying ``steps`` steps in ``nt`` threads (the pools
    and the robots' MjData made once, so that only the stepping is timed)."""

    def __init__(self, nsim: int, counts):
        import concurrent.futures

        import mujoco

        v = _robot("native")
        self.model = v.model
        self.datas = []
        for _ in range(nsim):
            d = mujoco.MjData(v.model)
            mujoco.mj_copyData(d, v.model, v.data)
            self.datas.append(d)
        self.pools = {nt: concurrent.futures.ThreadPoolExecutor(nt) for nt in counts}
        for nt in counts:
            self.rate(nt, 2)  # (the threads started)

    def rate(self, nthread: int, steps: int) -> float:
        import mujoco

        t0 = time.perf_counter()
        list(self.pools[nthread].map(lambda d: mujoco.mj_step(self.model, d, nstep=steps), self.datas))
        return len(self.datas) * steps / (time.perf_counter() - t0)

    def close(self) -> None:
        for pool in self.pools.values():
            pool.shutdown()


def _native_repetitions(cases, samples, threads, thr, drive, repeats, rounds, steps, say) -> None:
    """The timed repetitions of :func:`measure_native`, appended to ``samples``, ``thr`` and ``drive``.

    Every repetition times the cases in turn over ``rounds`` rounds of a share of their steps each, so that a
    case and the bare step it is divided by are timed within milliseconds of each other; then the threads, in
    rounds too; then the drive alone."""
    for rep in range(repeats):
        say(f"native: repetition {rep + 1}/{repeats}")
        per_step = dict.fromkeys(cases, 0.0)
        for _ in range(rounds):
            for k, v in cases.items():
                n = max(20, steps // 6) if k == "python" else steps
                per_step[k] += (_time_python if k == "python" else _time_native)(v, max(1, n // rounds)) / rounds
        for k in cases:
            samples[k].append(per_step[k])
        seconds = dict.fromkeys(thr, 0.0)  # per vehicle-step
        for _ in range(rounds):
            for nt in thr:
                seconds[nt] += 1.0 / threads.rate(nt, max(20, steps // 4))
        for nt in thr:
            thr[nt].append(rounds / seconds[nt])
        drive.append(_time_drive(steps))


def measure_native(repeats: int = 9, steps: int = 2000, *, quick: bool = False, progress=None) -> dict:
    """The robot on the native step against MuJoCo's own C loop, interleaved; medians (see report_native).

    Each repetition times every case over ``steps`` steps (the Python step over ``steps // 6``), in
    :data:`NATIVE_ROUNDS` rounds of a share each; a ratio is :func:`paired_median`: the median over the
    repetitions of the case's time over the bare step's in the same repetition.  ``quick``: two repetitions
    of two rounds of 60 steps, which only checks that it runs."""
    import os

    say = progress or (lambda msg: None)
    if quick:
        repeats, steps = 2, 60
    rounds = 2 if quick else NATIVE_ROUNDS
    kinds = ("bare", "native", "native_fixed", "python", "fluid")
    cases = {k: _robot(k) for k in kinds}
    resolutions = RESOLUTIONS[:1] if quick else RESOLUTIONS
    for st, rs in resolutions:
        cases[f"res{st}_{rs}"] = _robot("native", st, rs)
    kinds = tuple(cases)
    warm = 4 * 147 if quick else 12 * 147  # strokes, so that the wake holds its remembered filaments
    say("native: warming up")
    for k, v in cases.items():
        (_time_python if k == "python" else _time_native)(v, warm)
    samples = {k: [] for k in kinds}
    thr = {1: [], 2: []}
    drive = []
    threads = _Threads(4, thr)
    try:
        threads.rate(1, warm)  # (the four robots past the warm-up too)
        _native_repetitions(cases, samples, threads, thr, drive, repeats, rounds, steps, say)
    finally:
        threads.close()
    med = {k: statistics.median(v) for k, v in samples.items()}
    us = 1e6
    bare = med["bare"]
    ratios = {k: [c / b for c, b in zip(samples[k], samples["bare"], strict=True)] for k in kinds if k != "bare"}
    out = {"model": "hummingbird robot (passive pitch, motor drive)", "repeats": repeats, "rounds": rounds,
           "steps_per_case": steps, "quick": quick, "bare_us_per_step": bare * us,
           "bare_us_per_step_range": [min(samples["bare"]) * us, max(samples["bare"]) * us],
           "native_us_per_step": med["native"] * us,
           "native_ratio": paired_median(samples["native"], samples["bare"]),
           "native_ratio_range": [min(ratios["native"]), max(ratios["native"])],
           "native_fixed_us_per_step": med["native_fixed"] * us,
           "drive_us_per_step": statistics.median(drive) * us,
           "drive_share": paired_median(drive, samples["bare"]),
           "python_us_per_step": med["python"] * us, "python_ratio": paired_median(samples["python"], samples["bare"]),
           "fluid_us_per_step": med["fluid"] * us, "fluid_ratio": paired_median(samples["fluid"], samples["bare"]),
           "threads": {str(nt): statistics.median(v) for nt, v in thr.items()},
           "thread_speedup_2": paired_median(thr[2], thr[1]),
           "cores": os.cpu_count(),
           # every repetition's figures, so that the medians and paired ratios can be checked: us per step
           # (the drive's too), and vehicle-steps per second of the thread cases
           "samples_us_per_step": {**{k: [x * us for x in v] for k, v in samples.items()},
                                   "drive": [x * us for x in drive]},
           "samples_threads": {str(nt): list(v) for nt, v in thr.items()}}
    say("native: held-body loads by resolution")
    beats = (2, 2) if quick else (30, 30)
    ref_res = (16, 10) if quick else REFERENCE_RESOLUTION
    ref = held_loads(*ref_res, settle=beats[0], beats=beats[1])
    rows = []
    for st, rs in ((16, 10), *resolutions):
        lift, power = ref if (st, rs) == ref_res else held_loads(st, rs, settle=beats[0], beats=beats[1])
        key = "native" if (st, rs) == (16, 10) else f"res{st}_{rs}"
        rows.append({"strips": st, "remembered_strokes": rs, "us_per_step": med[key] * us,
                     "ratio": out["native_ratio"] if key == "native" else paired_median(samples[key], samples["bare"]),
                     "held_lift_n": lift, "held_power_w": power,
                     "lift_change": lift / ref[0] - 1.0, "power_change": power / ref[1] - 1.0})
    out["resolution"] = {"reference": {"strips": ref_res[0], "remembered_strokes": ref_res[1],
                                       "held_lift_n": ref[0], "held_power_w": ref[1]},
                         "settle_beats": beats[0], "beats": beats[1], "cases": rows}
    if not quick:
        say("native: flapsim hover (6 s, trim included, empty trim cache)")
        out["hover"] = _hover_wall(say)
    return out


def _hover_wall(say=lambda msg: None, cli_runs: int = 3) -> dict:
    """Wall time of the default 6 s ``flapsim hover`` from an empty trim cache (trim, linear model and orbit
    computed) and again from a warm one, in this process; then ``cli_runs`` times as a user runs it, the command
    ``python -m flapsim hover`` in a new process on the warm cache (its interpreter, imports and the compiled
    kernels' loading included)."""
    import os
    import subprocess
    import sys

    from . import scenario
    from .hover import sim

    old = os.environ.get("FLAPSIM_CACHE_DIR")
    with tempfile.TemporaryDirectory(prefix="flapsim-bench-cache-") as tmp:
        os.environ["FLAPSIM_CACHE_DIR"] = tmp
        try:
            sim._TRIMS.clear()  # this process's memory of trims, linear models and orbits too
            sim._LINEAR.clear()
            sim._ORBITS.clear()
            t0 = time.perf_counter()
            r = sim.run(scenario.load("hover"))
            cold = time.perf_counter() - t0
            sim._TRIMS.clear()
            sim._LINEAR.clear()  # the warm run reads them from the disk cache, as a new process would
            sim._ORBITS.clear()
            t0 = time.perf_counter()
            r_warm = sim.run(scenario.load("hover"))
            warm = time.perf_counter() - t0
            cli = []
            for k in range(cli_runs):
                say(f"native: the command flapsim hover, run {k + 1}/{cli_runs}")
                t0 = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "flapsim", "hover"], capture_output=True, text=True,
                                      timeout=600)
                if done.returncode:
                    tail = "\n".join(done.stderr.strip().splitlines()[-5:])
                    raise RuntimeError(f"the timed 'flapsim hover' failed (exit {done.returncode}):\n{tail}")
                cli.append(time.perf_counter() - t0)
        finally:
            if old is None:
                os.environ.pop("FLAPSIM_CACHE_DIR", None)
            else:
                os.environ["FLAPSIM_CACHE_DIR"] = old
    return {"sim_s": r.summary["sim_s"], "wall_s_trim_computed": cold, "wall_s_trim_cached": warm,
            "flight_wall_s": r_warm.summary["wall_s"], "command_wall_s": statistics.median(cli) if cli else None,
            "command_wall_s_runs": cli}


def report_native(r: dict) -> str:
    lines = [
        f"native step: {r['model']}, medians of {r['repeats']} interleaved repetitions of {r['steps_per_case']} steps"
        f" in {r['rounds']} rounds" + (" (QUICK MODE)" if r["quick"] else "")
        + "; ratios: the median of each repetition's case over its bare",
        f"  bare: mj_step(m, d, nstep) in MuJoCo's C loop, fixed controls: {r['bare_us_per_step']:8.1f} us/step   "
        f"({r['bare_us_per_step_range'][0]:.1f}-{r['bare_us_per_step_range'][1]:.1f} over the repetitions)",
        f"  full model + drive, native step:                 {r['native_us_per_step']:8.1f} us/step   "
        f"x{r['native_ratio']:.2f} bare (x{r['native_ratio_range'][0]:.2f}-{r['native_ratio_range'][1]:.2f})",
        f"    the same with the drive off (fixed voltage):   {r['native_fixed_us_per_step']:8.1f} us/step   (the "
        "wings then barely move: this is not the drive's share alone)",
        f"    the drive alone (both motors' waveform, compiled loop): {r['drive_us_per_step']:8.3f} us/step   "
        f"x{r['drive_share']:.4f} bare",
        f"  the Python step (reference engine):              {r['python_us_per_step']:8.1f} us/step   "
        f"x{r['python_ratio']:.2f} bare",
        f"  MuJoCo's ellipsoid fluid model instead:          {r['fluid_us_per_step']:8.1f} us/step   "
        f"x{r['fluid_ratio']:.2f} bare",
        f"  4 native robots of one model in threads: 1 thread {r['threads']['1']:.0f}, 2 threads "
        f"{r['threads']['2']:.0f} vehicle-steps/s (x{r['thread_speedup_2']:.2f}; {r['cores']} cores)",
    ]
    res = r.get("resolution")
    if res:
        ref = res["reference"]
        lines.append(f"  by resolution (native step; held-body mean lift and aerodynamic power over {res['beats']} "
                     f"wingbeats against {ref['strips']} strips and {ref['remembered_strokes']} strokes: "
                     f"{1e3 * ref['held_lift_n']:.2f} mN, {ref['held_power_w']:.3f} W):")
        for c in res["cases"]:
            lines.append(f"    {c['strips']:2d} strips, {c['remembered_strokes']:2d} remembered strokes: "
                         f"{c['us_per_step']:6.1f} us/step  x{c['ratio']:.2f} bare   lift {100 * c['lift_change']:+.2f} %"
                         f"  power {100 * c['power_change']:+.2f} %")
    if "hover" in r:
        h = r["hover"]
        lines.append(f"  flapsim hover ({h['sim_s']:.0f} s), in this process: {h['wall_s_trim_computed']:.1f} s wall "
                     f"with the trim computed, {h['wall_s_trim_cached']:.1f} s with it cached (of which the flight "
                     f"{h['flight_wall_s']:.1f} s)")
        if h.get("command_wall_s") is not None:
            lines.append(f"  the command flapsim hover, cache warm, a new process each: {h['command_wall_s']:.2f} s "
                         f"(median of {', '.join(f'{w:.2f}' for w in h['command_wall_s_runs'])})")
    return "\n".join(lines)


def measure(repeats: int = 9, steps: int = 2000, *, quick: bool = False, progress=None) -> dict:
    """Run the benchmark; return medians (seconds) and derived figures.  ``quick``: tiny runs, checks it works."""
    from . import robofly

    if quick:
        repeats, steps = 1, 60
    say = progress or (lambda msg: None)
    cases = {"bare": _vehicle("none"), "aero": _vehicle(), "fluid": _vehicle("mujoco-fluid"),
             "aero_reference": _vehicle(backend="reference")}
    cases.update({f"strips{n}": _vehicle(strips=n) for n in STRIPS if n != 16})
    cases.update({f"remembered{k}": _vehicle(remembered=k) for k in REMEMBERED if k != 10})
    per_stroke = _steps_per_stroke(cases["bare"])
    warm_strokes = 2 if quick else 12
    warm = warm_strokes * per_stroke
    warm_for = {name: (max(REMEMBERED) + 2) * per_stroke if name == "remembered20" and not quick else warm
                for name in cases}
    ref_steps = max(20, steps // 6)  # the reference is ~10x slower: fewer steps, the same median statistics
    say("warming up (compiling the kernels)")
    for v in cases.values():
        _time_case(v, 10, 10)
    samples: dict[str, list[float]] = {k: [] for k in cases}
    samples.update({"robofly": [], "recorded": [], "share": []})
    tmp = Path(tempfile.mkdtemp(prefix="flapsim-bench-"))
    cycles = 0.25 if quick else 4.0
    for rep in range(repeats):  # interleaved: each repetition measures everything once
        say(f"repetition {rep + 1}/{repeats}")
        for name, v in cases.items():
            samples[name].append(_time_case(v, ref_steps if name == "aero_reference" else steps, warm_for[name]))
        r = robofly.run(cycles=cycles)
        samples["robofly"].append(r.wall_s)
        rec = robofly.run(cycles=cycles, rrd=tmp / "bench.rrd")
        samples["recorded"].append(rec.wall_s)
        samples["share"].append(rec.recorder_s / (rec.wall_s - rec.recorder_s))
    med = {k: statistics.median(v) for k, v in samples.items()}
    say("two processes at once")
    par_steps = steps if not quick else 30
    one = _parallel(par_steps, warm, 1)
    two = _parallel(par_steps, warm, 2)
    h = cases["bare"].model.opt.timestep
    us = 1e6
    by_strips = {n: med["aero" if n == 16 else f"strips{n}"] * us for n in STRIPS}
    by_remembered = {k: med["aero" if k == 10 else f"remembered{k}"] * us for k in REMEMBERED}
    return {
        "model": "hummingbird (actuated)",
        "timestep_s": h,
        "strips_per_wing": 16,
        "remembered_strokes": 10,
        "repeats": repeats,
        "steps_per_case": steps,
        "quick": quick,
        "bare_us_per_step": med["bare"] * us,
        "aero_us_per_step": med["aero"] * us,
        "fluid_us_per_step": med["fluid"] * us,
        "aero_reference_us_per_step": med["aero_reference"] * us,
        "ratio": paired_median(samples["aero"], samples["bare"]),
        "fluid_ratio": paired_median(samples["fluid"], samples["bare"]),
        "reference_ratio": paired_median(samples["aero_reference"], samples["bare"]),
        "realtime_factor": h / med["aero"],
        "samples_us_per_step": {k: [x * us for x in samples[k]] for k in ("bare", "aero", "fluid", "aero_reference")},
        "aero_us_per_step_by_strips": by_strips,
        "aero_us_per_step_by_remembered_strokes": by_remembered,
        "parallel": {"processes": 2, "one_us_per_step": one * us, "two_us_per_step": two * us,
                     "slowdown": two / one},
        "robofly": {"cycles": cycles, "wall_s": med["robofly"], "sim_s": cycles / robofly.FREQUENCY_HZ,
                    "realtime_factor": cycles / robofly.FREQUENCY_HZ / med["robofly"],
                    "recorded_wall_s": med["recorded"], "recording_share": med["share"]},
    }


def report(r: dict) -> str:
    lines = [
        f"flapsim bench: {r['model']}, timestep {r['timestep_s'] * 1e3:g} ms, {r['strips_per_wing']} strips per wing, "
        f"{r['remembered_strokes']} remembered strokes",
        f"medians of {r['repeats']} interleaved repetitions of {r['steps_per_case']} steps; ratios: the median of each "
        "repetition's case over its A" + (" (QUICK MODE: checks that it runs, the figures mean nothing)" if r["quick"] else ""),
        f"  A  bare MuJoCo (drive + mj_step):          {r['bare_us_per_step']:8.1f} us/step",
        f"  B  + flapsim, full model (compiled):       {r['aero_us_per_step']:8.1f} us/step   B/A {r['ratio']:.2f}"
        f"   real time x{r['realtime_factor']:.2f}",
        f"  C  + MuJoCo ellipsoid fluid model:         {r['fluid_us_per_step']:8.1f} us/step   C/A {r['fluid_ratio']:.2f}",
        f"     + flapsim, numpy reference backend:     {r['aero_reference_us_per_step']:8.1f} us/step   "
        f"ratio {r['reference_ratio']:.1f}",
        "  B by strips per wing: " + ", ".join(f"{n}: {v:.1f}" for n, v in r["aero_us_per_step_by_strips"].items())
        + " us/step",
        "  B by remembered strokes: " + ", ".join(
            f"{k}: {v:.1f}" for k, v in r["aero_us_per_step_by_remembered_strokes"].items()) + " us/step",
        f"  two B runs in two processes at once: {r['parallel']['two_us_per_step']:.1f} us/step each, one alone "
        f"{r['parallel']['one_us_per_step']:.1f} (x{r['parallel']['slowdown']:.2f})",
        f"  Robofly {r['robofly']['cycles']:g}-cycle run: {r['robofly']['wall_s']:.2f} s wall for "
        f"{r['robofly']['sim_s']:.1f} s simulated (x{r['robofly']['realtime_factor']:.0f} real time); with a Rerun "
        f"recording of every step {r['robofly']['recorded_wall_s']:.2f} s, logging "
        f"{100 * r['robofly']['recording_share']:.0f} % of the simulation's wall time",
    ]
    return "\n".join(lines)


def main(args) -> int:
    import sys

    say = lambda msg: print(f"bench: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    nat = measure_native(repeats=max(1, int(args.repeats)), steps=max(10, int(args.steps)), quick=args.quick,
                         progress=say)
    r = measure(repeats=max(1, int(args.repeats)), steps=max(10, int(args.steps)), quick=args.quick, progress=say)
    r["native"] = nat
    print(json.dumps(r, indent=2) if args.json else report_native(nat) + "\n" + report(r))
    return 0
