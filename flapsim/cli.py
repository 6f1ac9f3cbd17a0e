"""The ``flapsim`` command line.

    flapsim robofly [--timing NAME] [--cycles N] [--compare mujoco-fluid] [--json] [--out DIR] [--rrd PATH]
    flapsim hover [SCENARIO] [--seconds S] [--json] [--rrd PATH]
    flapsim bench
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from . import __version__

__all__ = ["main"]


def _progress(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def _features(runs: dict, f: float, start_phase: float = 0.0) -> dict:
    """The behaviours the paper describes, measured on the traces (Section 9.1).  ``start_phase``: the cycle
    phase at t = 0 (--start-phase): stroke k spans cycle phase [k/2, k/2 + 1/2), so a run that starts at 0.1
    flies only the end of stroke 0's first quarter."""
    full = runs["+ added mass, 1/2 KJ"]
    t = full.t
    phase = (t * f + start_phase) * 2.0  # in strokes; stroke 0 is the one the run starts in
    stroke = np.floor(phase + 1e-9).astype(int)
    early = (phase - stroke) < 0.25  # the first quarter of each stroke, where the starting peak is
    first = stroke == 0

    def peak(y, m):
        return float(np.max(y[m])) if np.any(m) else float("nan")

    def near_reversal(r):
        ph = (r.t * f + start_phase) * 2.0
        return np.abs(ph - np.round(ph)) < 0.12

    qs, qsp = runs["quasi-steady"], runs["+ Polhamus"]
    later = [peak(full.lift, early & (stroke == k)) for k in range(1, int(stroke.max()) + 1)
             if np.any(early & (stroke == k))]
    return {
        "quasi_steady_over_measured": runs["quasi-steady"].cycle_mean_lift / 0.40,
        "rotation_peak_lift_N": {"quasi-steady": peak(qs.lift, near_reversal(qs)),
                                 "+ Polhamus": peak(qsp.lift, near_reversal(qsp))},
        "wagner_mean_lift_N": float(np.mean(full.lift_by["wagner"])),
        "secondary_wake_first_stroke_max_abs_N": float(np.max(np.abs(full.lift_by["kussner"][first]))),
        "first_stroke_early_peak_over_later": peak(full.lift, early & first) / float(np.mean(later)),
    }


def _plot(path: Path, runs: dict, *, measured: bool = True, periodic: bool = True) -> Path | None:
    """One wingbeat cycle of every stage against t/T, as the paper plots its forces: each stage's run
    phase-averaged over its cycles after the first (RoboflyRun.phase_average), lift above and drag below; ``measured``: Robofly's measured means as labelled lines (they
    are the advanced timing's); ``periodic``: the runs were flown until periodic (else a fixed length)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    from .robofly import FREQUENCY_HZ

    fig, axes = plt.subplots(2, 1, figsize=(11, 7), sharex=True, constrained_layout=True)
    colours = plt.get_cmap("tab10")
    averaged = set()
    for k, (name, r) in enumerate(runs.items()):
        for ax, y in ((axes[0], r.lift), (axes[1], r.drag)):
            x, mean, lo, hi, n = r.phase_average(y)  # over the cycles after the first (the start from rest)
            ax.plot(x, mean, lw=1.1, color=colours(k % 10), label=name)
            if n > 1:
                ax.fill_between(x, lo, hi, color=colours(k % 10), alpha=0.12, lw=0)
            averaged.add(n)
    for ax, mean, what in ((axes[0], 0.40, "lift"), (axes[1], 0.60, "drag")) if measured else ():
        ax.axhline(mean, color="k", ls=":", lw=1.2, label=f"measured mean {what}, {mean:.2f} N (Robofly)")
    axes[0].set_ylabel("lift F_V (N)")
    axes[1].set_ylabel("drag, opposing the motion (N)")
    span = (f"{min(averaged)}-{max(averaged)}" if len(averaged) > 1 else f"{min(averaged)}") if averaged else "0"
    axes[1].set_xlabel(f"t / T: phase-averaged over each run's cycles after the first ({span} cycles; the band: "
                       "their lowest and highest value at each phase)" + ("" if periodic else ", a fixed-length run"))
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    axes[1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    fig.suptitle("Robofly, indicial-Polhamus build-up (flapsim): one phase-averaged cycle per stage", fontsize=11)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _writable_dir(path: Path) -> str | None:
    """Why ``path`` cannot hold output files (None if it can): checked before any simulation."""
    p = Path(path)
    for parent in (p, *p.parents):
        if parent.exists():
            if not parent.is_dir():
                return f"{parent} is not a folder"
            import os

            if not os.access(parent, os.W_OK | os.X_OK):
                return f"{parent} is not writable: it cannot hold new files"
            import tempfile

            try:  # (os.access lets root through where nothing can be created, e.g. under /proc)
                with tempfile.TemporaryFile(dir=parent):
                    pass
            except OSError as e:
                return f"{parent} cannot hold new files ({e.strerror or e})"
            return None
    return None


def _timing_label(timing) -> str:
    from .kinematics import ROTATION_TIMINGS

    dur, start = ROTATION_TIMINGS[timing] if isinstance(timing, str) else timing
    return f"flip over {dur:g} of a cycle, starting {start:+g} from reversal"


def _recording(files) -> str:
    """The recording's file, or its segments (a long run: flapsim.viz.recorder), with how to open them."""
    if len(files) == 1:
        return f"{files[0]} (open it with: rerun {files[0]})"
    return (f"{files[0]} and {len(files) - 1} more segment file(s) of the same recording (open them together: "
            f"rerun {' '.join(map(str, files))})")


def _bad_video(args) -> str | None:
    """Why ``--video`` / ``--video-slowdown`` cannot be used (None if they can): checked before any work."""
    from .viz.video import VideoError, check_path

    try:
        check_path(args.video)
    except VideoError as exc:
        return str(exc)
    if not (math.isfinite(args.video_slowdown) and args.video_slowdown > 0):
        return f"--video-slowdown must be a positive number, got {args.video_slowdown}"
    return None


def _bad_file(path) -> str | None:
    """Why an output file cannot be written at ``path`` (None if it can): checked before any simulation."""
    p = Path(path)
    if p.is_dir():
        return "is a folder, not a file"
    return _writable_dir(p.parent)


#: The most memory a Robofly run may ask for its traces, bytes.
MAX_TRACE_BYTES = 4 * 2**30


def cmd_robofly(args) -> int:
    from . import robofly
    from .kinematics import ROTATION_TIMINGS

    quiet = args.json
    why = _writable_dir(args.out)
    if why:
        print(f"flapsim robofly: --out {args.out}: {why}", file=sys.stderr)
        return 2
    if args.rrd and (why := _bad_file(args.rrd)):
        print(f"flapsim robofly: --rrd {args.rrd}: {why}", file=sys.stderr)
        return 2
    if args.video and (why := _bad_video(args)):
        print(f"flapsim robofly: {why}", file=sys.stderr)
        return 2
    h = args.timestep if args.timestep is not None else 0.006
    cycles_max = args.cycles if args.cycles is not None else robofly.MAX_CYCLES
    need = cycles_max / robofly.FREQUENCY_HZ / h * 15 * 8  # 15 float64 traces per step
    if need > MAX_TRACE_BYTES:
        print(f"flapsim robofly: {cycles_max:g} cycles at a {h:g} s timestep need {need / 2**30:.1f} GiB for the "
              f"traces (at most {MAX_TRACE_BYTES / 2**30:.0f} GiB): fly fewer cycles or a longer timestep",
              file=sys.stderr)
        return 2
    if args.sweep or args.sensitivity:
        from . import validation

        try:
            table = validation.sweep(progress=None if quiet else lambda m: _progress(m, False)) if args.sweep else \
                validation.sensitivity(progress=None if quiet else lambda m: _progress(m, False))
        except robofly.RoboflyError as exc:
            print(f"flapsim robofly: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        print(json.dumps(table, indent=2) if args.json else validation.format_table(table))
        return 0
    if args.wake_log:
        rows = []
        try:
            cfg = None
            if args.wake != "default":
                from .aero import AeroConfig, Descent, Shedding

                cfg = {"literal": AeroConfig.paper_literal(kutta_fraction=0.5),
                       "first-round": AeroConfig(kutta_fraction=0.5, shedding=Shedding.QUASI_STEADY,
                                                 descent=Descent.MOMENTUM)}[args.wake]
            robofly.run(kutta_fraction=0.5, config=cfg, timing=args.timing, cycles=args.cycles or 16,
                        timestep=args.timestep, start_phase=args.start_phase, wake_log=rows)
        except robofly.RoboflyError as exc:
            print(f"flapsim robofly: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        if args.json:
            print(json.dumps({"wake": args.wake, "strokes": rows}, indent=2))
            return 0
        print(f"the returning wake per stroke ({args.wake} wake, full model with 1/2 KJ; at the max-chord strip; "
              "filaments newest first)")
        print(f"{'stroke':>6}{'u_i m/s':>9}{'w_N m/s':>9}{'Kussner N':>10}   filament height m / |Gamma| m^2/s")
        for r in rows:
            fil = "  ".join(f"{z:+.3f}/{g:.3f}" for z, g in zip(r["filament_z_m"][:4], r["filament_gamma_m2_s"][:4]))
            print(f"{r['stroke']:>6}{r['downwash_m_s']:9.4f}{r['mean_w_N_m_s']:9.4f}{r['mean_kussner_lift_N']:10.3f}   "
                  f"{fil}{' ...' if len(r['filament_z_m']) > 4 else ''}")
        return 0
    runs = {}
    wall_all = time.perf_counter()
    cycles = args.cycles
    try:
        for name, (comps, kf, _) in robofly.STAGES.items():
            _progress(f"[flapsim robofly] stage {len(runs) + 1}/{len(robofly.STAGES)}: {name}", quiet)
            runs[name] = robofly.run(components=comps, kutta_fraction=kf, timing=args.timing, cycles=cycles,
                                     timestep=args.timestep, start_phase=args.start_phase)
        record = filmed = None
        if args.rrd or args.video:  # one more full-model run, recorded and/or filmed
            _progress(f"[flapsim robofly] the full model (1/2 KJ) to {' and '.join(filter(None, (args.rrd, args.video)))}",
                      quiet)
            run = robofly.run(kutta_fraction=0.5, timing=args.timing, cycles=cycles, timestep=args.timestep,
                              start_phase=args.start_phase, rrd=args.rrd, rrd_every=args.rrd_every,
                              rrd_strip_arrows=args.strip_arrows,
                              video={"path": args.video, "slowdown": args.video_slowdown} if args.video else None)
            record = run if args.rrd else None
            filmed = run if args.video else None
        fluid = None
        if args.compare == "mujoco-fluid":
            _progress("[flapsim robofly] MuJoCo's ellipsoid fluid model, same wing and kinematics", quiet)
            fluid = robofly.run(mujoco_fluid=True, timing=args.timing, cycles=cycles or robofly.PAPER_WINDOW_CYCLES,
                                timestep=args.timestep, start_phase=args.start_phase)
    except robofly.RoboflyError as exc:
        done = ", ".join(runs) or "none"
        print(f"flapsim robofly: {type(exc).__name__} in stage {len(runs) + 1}: {exc} (stages finished: {done})",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the finished stages' traces are kept, one line says so
        kept = ""
        if runs:
            path = robofly.save_traces(Path(args.out) / "robofly_traces.npz", runs)
            kept = f"; the finished stages' traces are in {path} ({', '.join(runs)})"
        print(f"flapsim robofly: interrupted in stage {len(runs) + 1} of {len(robofly.STAGES)}{kept}",
              file=sys.stderr)
        return 130
    wall_all = time.perf_counter() - wall_all
    best = runs["+ added mass, 1/2 KJ"]
    out = Path(args.out)
    traces = robofly.save_traces(out / "robofly_traces.npz", {**runs, **({"mujoco fluid": fluid} if fluid else {})})
    measured = args.timing == "advanced"  # Robofly's measured means (paper Section 9) are for this timing
    png = _plot(out / "robofly_lift_drag.png", runs, measured=measured, periodic=cycles is None)
    dur, start = ROTATION_TIMINGS[args.timing]
    steps_per_beat = best.steps_per_cycle

    def stage_summary(r):
        return {"cycle_mean_lift_N": r.cycle_mean_lift, "cycle_mean_drag_N": r.cycle_mean_drag,
                "converged_after_cycles": r.converged_after,
                "window_mean_lift_N": r.window_mean(r.lift), "window_mean_drag_N": r.window_mean(r.drag),
                "mean_lift_N": r.mean_lift, "mean_drag_N": r.mean_drag, "cycles_flown": r.steps / r.steps_per_cycle,
                "wall_s": r.wall_s}

    result = {
        "flapsim_version": __version__,
        "timing": args.timing,
        "flip_duration_cycles": dur,
        "flip_start_cycles": start,
        "cycles": cycles,
        "periodic_tolerance": robofly.PERIODIC_TOLERANCE,
        "steps_per_wingbeat": steps_per_beat,
        "cycle_mean_lift_N": best.cycle_mean_lift,
        "cycle_mean_drag_N": best.cycle_mean_drag,
        "converged_after_cycles": best.converged_after,
        "window_mean_lift_N": best.window_mean(best.lift),
        "window_mean_drag_N": best.window_mean(best.drag),
        "mean_lift_N": best.mean_lift,
        "mean_drag_N": best.mean_drag,
        "measured_mean_lift_N": robofly.MEASURED_LIFT_N,
        "measured_mean_drag_N": robofly.MEASURED_DRAG_N,
        "paper_mean_lift_N": 0.37,
        "paper_mean_drag_N": 1.00,
        "measured_timing": "advanced",  # the measured means' rotation timing (paper Section 9)
        "lift_error_vs_measured": best.cycle_mean_lift / robofly.MEASURED_LIFT_N - 1.0 if measured else None,
        "stages": {n: stage_summary(r) for n, r in runs.items()},
        "features": _features(runs, robofly.FREQUENCY_HZ, args.start_phase),
        "servo_tracking_max_error_deg": max(r.tracking_deg for r in runs.values()),
        "wall_s": best.wall_s,
        "wall_all_stages_s": wall_all,
        "traces": str(traces),
        "figure": str(png) if png else None,
    }
    if fluid is not None:
        result["mujoco_fluid"] = {"mean_lift_N": fluid.mean_lift, "mean_drag_N": fluid.mean_drag,
                                  "cycles": fluid.steps / fluid.steps_per_cycle}
    if record is not None:
        sim_wall = record.wall_s - record.recorder_s
        result["rrd"] = {"path": str(args.rrd), "files": list(record.rrd_files), "logging_s": record.recorder_s,
                         "simulation_s": sim_wall,
                         "logging_share_of_simulation": record.recorder_s / sim_wall}
    if filmed is not None:
        result["video"] = filmed.video
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    how = (f"each stage flown until its per-cycle means settle to {100 * robofly.PERIODIC_TOLERANCE:g} %"
           if cycles is None else f"{cycles:g} cycles")
    print(f"Robofly (paper Sections 8-9): {args.timing} rotation ({_timing_label(args.timing)}), {how}, "
          f"{steps_per_beat} steps per wingbeat")
    label = "periodic state" if cycles is None else "last cycle"
    print(f"{'stage':<24}{'lift N':>9}{'drag N':>9}{'cycles':>8}   the paper (Section 9); {label}: one cycle's mean")
    for name, (_, _, words) in robofly.STAGES.items():
        r = runs[name]
        conv = f"{r.converged_after:d}" if r.converged_after else f"{r.steps / r.steps_per_cycle:g}"
        print(f"{name:<24}{r.cycle_mean_lift:9.3f}{r.cycle_mean_drag:9.3f}{conv:>8}   {words}")
    if fluid is not None:
        print(f"{'MuJoCo ellipsoid fluid':<24}{fluid.mean_lift:9.3f}{fluid.mean_drag:9.3f}{'':>8}   "
              "(flapsim off: what MuJoCo alone gives; stateless, so any window)")
    if measured:
        print(f"{'measured (Dickinson)':<24}{0.40:9.2f}{0.60:9.2f}{'4':>8}   the paper's 8 strokes")
        print(f"{'the paper model':<24}{0.37:9.2f}{1.00:9.2f}{'4':>8}")
    else:
        print(f"(Robofly's measured means, 0.40 N lift and 0.60 N drag, and the paper's model are for the advanced "
              f"timing, not {args.timing}: no comparison)")
    feat = result["features"]
    conv = f"converged after {best.converged_after} cycles" if best.converged_after else "fixed length"
    vs = ((f" ({100 * result['lift_error_vs_measured']:+.1f} % vs measured)", f" ({100 * (best.cycle_mean_drag / 0.60 - 1):+.1f} %)")
          if measured else ("", ""))
    print(f"full model, 1/2 Kutta-Joukowski added mass, {'periodic state' if cycles is None else 'last cycle'} "
          f"({conv}): lift {best.cycle_mean_lift:.3f} N{vs[0]}, drag {best.cycle_mean_drag:.3f} N{vs[1]}")
    if result["window_mean_lift_N"] is not None:
        start = "" if args.start_phase == 0 else f"; this run from cycle phase {args.start_phase:g}, not from rest"
        print(f"the paper's window (its data: the first 8 strokes, 4 cycles, from rest{start}): lift "
              f"{result['window_mean_lift_N']:.3f} N, drag {result['window_mean_drag_N']:.3f} N")
    print(f"rotation lift peak: {feat['rotation_peak_lift_N']['quasi-steady']:.2f} N quasi-steady, "
          f"{feat['rotation_peak_lift_N']['+ Polhamus']:.2f} N with Polhamus; "
          f"secondary wake in the first stroke: {feat['secondary_wake_first_stroke_max_abs_N']:.1g} N; "
          f"first stroke's starting peak / later ones: {feat['first_stroke_early_peak_over_later']:.2f}")
    print(f"servo tracking: max error {result['servo_tracking_max_error_deg']:.3f} deg")
    print(f"wall: {best.wall_s:.2f} s for the full-model run ({wall_all:.1f} s for every stage)")
    print(f"traces: {traces}" + (f"; figure: {png}" if png else " (install matplotlib for a figure)"))
    if filmed is not None:
        v = filmed.video
        print(f"video: {v['path']} ({v['frames']} frames, {1 / v['slowdown']:g}x faster than real time)"
              if v["slowdown"] < 1 else f"video: {v['path']} ({v['frames']} frames, {v['slowdown']:g}x slower "
              "than real time)")
    if record is not None:
        r = result["rrd"]
        print(f"rerun recording: {_recording(r['files'] or [args.rrd])}; logging took "
              f"{r['logging_s']:.2f} s, {100 * r['logging_share_of_simulation']:.0f} % of the simulation's "
              f"{r['simulation_s']:.2f} s")
    return 0


def cmd_hover(args) -> int:
    from . import scenario as scenario_mod
    from .hover import sim

    try:
        sc = scenario_mod.load(args.scenario)
    except scenario_mod.ScenarioError as exc:
        print(f"flapsim hover: {exc}", file=sys.stderr)
        return 2
    if args.seconds is not None and not (0 < args.seconds <= 600):
        print("flapsim hover: --seconds must lie in (0, 600]", file=sys.stderr)
        return 2
    import dataclasses

    if args.controller is not None:
        sc = dataclasses.replace(sc, controller_kind=args.controller)
    if args.variant is not None:
        sc = dataclasses.replace(sc, variant=args.variant)
    from .coupling import NonFiniteForceError, SimulationDivergedError
    from .hover.trim import TrimError

    if args.rrd and (why := _bad_file(args.rrd)):
        print(f"flapsim hover: --rrd {args.rrd}: {why}", file=sys.stderr)
        return 2
    if getattr(args, "rrd_every", None) is not None:
        sc = dataclasses.replace(sc, rrd_every=args.rrd_every)
    if getattr(args, "plot", None):
        if Path(args.plot).suffix.lower() not in (".png", ".pdf", ".svg"):
            print(f"flapsim hover: --plot {args.plot}: give a .png, .pdf or .svg file", file=sys.stderr)
            return 2
        if why := _bad_file(args.plot):
            print(f"flapsim hover: --plot {args.plot}: {why}", file=sys.stderr)
            return 2
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:  # checked before the flight
            print('flapsim hover: --plot needs matplotlib: pip install "flapsim[plot]"', file=sys.stderr)
            return 2
    from .viz.video import VideoError as VideoErrorType

    video = None
    if args.video:
        if why := _bad_video(args):
            print(f"flapsim hover: {why}", file=sys.stderr)
            return 2
        video = {"path": args.video, "slowdown": args.video_slowdown}
    viewer = None
    if getattr(args, "view", False):
        if not (math.isfinite(args.slowdown) and args.slowdown > 0):
            print(f"flapsim view: --slowdown must be a positive number, got {args.slowdown}", file=sys.stderr)
            return 2
        try:
            launch = _viewer_launcher()
        except RuntimeError as exc:
            print(f"flapsim view: {exc}", file=sys.stderr)
            return 2
        viewer = {"launch": launch, "slowdown": args.slowdown}
    try:
        res = sim.run(sc, seconds=args.seconds, rrd=args.rrd, progress=not args.json, video=video, viewer=viewer)
    except VideoErrorType as exc:
        print(f"flapsim hover: {exc}", file=sys.stderr)
        return 2
    except TrimError as exc:
        print(f"flapsim hover: the vehicle cannot be trimmed: {exc}", file=sys.stderr)
        return 1
    except (SimulationDivergedError, NonFiniteForceError, FloatingPointError) as exc:
        print(f"flapsim hover: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    s = res.summary
    if getattr(args, "plot", None):
        from .viz.figures import FigureError, hover_figure

        try:
            s["figure"] = str(hover_figure(res, args.plot, title=f"{sc.name}: {sc.description}"))
        except FigureError as exc:
            print(f"flapsim hover: {exc}", file=sys.stderr)
            return 1
    if args.json:
        print(json.dumps(s, indent=2, allow_nan=False))
        return 0
    tr = s["trim"]
    print(f"{sc.name}: {sc.description} [controller: {s['controller']}]")
    unit = "V" if sc.variant == "robot" else "rad"  # the robot's commands are voltages
    print(f"held-body trim: amplitude {tr['amplitude']:.4f} {unit}, bias {tr['bias']:+.4f} {unit}, body pitch "
          f"{tr['body_pitch_deg']:+.2f} deg at {tr['frequency']:g} Hz; residual force "
          f"{max(abs(v) for v in tr['residual_force_N']):.1e} N, moment {max(abs(v) for v in tr['residual_moment_Nm']):.1e} N m")
    st = s.get("start", {})
    if st.get("from") == "orbit":
        print(f"start: on its free hover motion after {st['settled_s']:g} s of closed-loop flight (amplitude "
              f"{st['amplitude']:.4f} {unit}, bias {st['bias']:+.4f} {unit}, body pitch {st['body_pitch_deg']:+.2f} deg"
              + (f", common split {st['common_split']:+.4f}" if st.get("common_split") else "")
              + ": the controller regulates about these, not the held-body trim above)")
    elif st:
        print(f"start: released after {st.get('hold_beats')} wingbeats with the body held at the trim")
    if s["position_rms_m"] is None:
        print(f"after {s['settle_after_s']:g} s: nothing to measure, the run ended at {s['sim_s']:g} s "
              f"(fly longer than the scenario's settle_after_s for the position and tilt figures)")
    else:
        print(f"after {s['settle_after_s']:g} s: position error RMS {100 * s['position_rms_m']:.2f} cm, max "
              f"{100 * s['position_max_m']:.2f} cm; max tilt {s['max_tilt_deg']:.2f} deg (hover attitude "
              f"{s['mean_tilt_deg']:.2f} deg from the vertical, rocking up to {s['max_rocking_deg']:.2f} deg about it)")
    print(f"settled (within {100 * s['settle_band_m']:g} cm for good) at {s['settle_s']:.2f} s; mean aerodynamic power "
          f"{s['mean_aero_power_W']:.3f} W; closest joint limit {s['min_joint_limit_margin_rad']:+.3f} rad")
    if "open_loop_growth" in s:
        g = s["open_loop_growth"]
        dbl = f"{g['doubling_s']:.3f} s" if g.get("doubling_s") else "n/a"
        if g.get("why"):
            print(f"open loop: no growth to measure: {g['why']}")
        elif g.get("method") == "extrema":
            print(f"open loop (feedback off after {sc.open_loop_after_s:g} s): the {g['mode']} motion swings with period "
                  f"{g['period_s']:.2f} s; its amplitude doubles every {dbl} (from the swings' extrema)")
        else:
            print(f"open loop: the {g['mode']} motion grows fastest; amplitude doubling time {dbl} "
                  "(log-linear fit from 1 to 30 deg)")
    if "figure" in s:
        print(f"figure: {s['figure']}")
    if s.get("viewer_closed_at_s") is not None:
        print(f"viewer closed at t = {s['viewer_closed_at_s']:.3f} s: the run ended there")
    print(f"simulated {s['sim_s']:.2f} s in {s['wall_s']:.1f} s wall" + (f"; recording: {_recording(s.get('rrd_files') or [args.rrd])}" if args.rrd else "")
          + (f"; video: {s['video']['path']} ({s['video']['frames']} frames, {s['video']['slowdown']:g}x slower than "
             "real time)" if "video" in s else ""))
    return 0


def _viewer_launcher():
    """MuJoCo's passive viewer, or RuntimeError saying why it cannot open here."""
    import os

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and sys.platform.startswith("linux"):
        raise RuntimeError("the viewer needs a display (DISPLAY is not set); headless, write a video instead: "
                           "flapsim hover --video out/hover.mp4")
    if os.environ.get("MUJOCO_GL", "glfw").lower() not in ("glfw", ""):
        raise RuntimeError(f"the viewer needs MUJOCO_GL=glfw (it is {os.environ['MUJOCO_GL']!r})")
    import mujoco.viewer

    return lambda m, d: mujoco.viewer.launch_passive(m, d)


def cmd_view(args) -> int:
    args.view, args.rrd, args.video, args.json, args.plot, args.rrd_every = True, None, None, False, None, None
    return cmd_hover(args)


def cmd_modes(args) -> int:
    from .aero import AeroConfig
    from .hover import sim

    say = None if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    if args.beats < 1:
        print("flapsim modes: --beats must be an integer >= 1", file=sys.stderr)
        return 2
    if args.about == "orbit" and args.variant != "robot":
        print(f"flapsim modes: --from orbit: the {args.variant} variant has no orbit (the robot only)", file=sys.stderr)
        return 2
    lm = sim.linear_for(args.variant, AeroConfig(), progress=say, beats=args.beats, about=args.about)
    if args.json:
        print(json.dumps({"variant": args.variant, "trim": lm.trim.as_dict(), **lm.as_dict()}, indent=2))
        return 0
    print(lm.report())
    return 0


def cmd_tune(args) -> int:
    from .tune import main as tune_main

    return tune_main(args)


def cmd_bench(args) -> int:
    from .bench import main as bench_main

    if args.repeats < 1 or args.steps < 10:
        print(f"flapsim bench: --repeats must be >= 1 and --steps >= 10, got {args.repeats} and {args.steps}",
              file=sys.stderr)
        return 2
    return bench_main(args)


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in its help, unless the help already says it (or there is none to show)."""

    def _get_help_string(self, action):
        h = action.help or ""
        # (by identity: a default of 0 is a value to show, not "no default" as False is)
        if "default" in h or action.default is None or action.default is False or action.default == argparse.SUPPRESS:
            return h
        return super()._get_help_string(action)


def _terminate(signum, frame):
    raise KeyboardInterrupt  # SIGTERM ends a run as Ctrl-C does: the recordings are closed on the way out


def main(argv=None) -> int:
    from ._display import default_gl
    from .kinematics import ROTATION_TIMINGS

    default_gl()  # headless (no display): MuJoCo's offscreen renderer through EGL, unless the user chose one

    p = argparse.ArgumentParser(prog="flapsim", description="The indicial-Polhamus aerodynamics in MuJoCo",
                                epilog="examples: flapsim hover --rrd out/hover.rrd; flapsim robofly; "
                                       "flapsim COMMAND --help")
    p.add_argument("--version", action="version", version=f"flapsim {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("robofly", help="the paper's Robofly validation, stage by stage", formatter_class=_Help,
                       epilog='examples: flapsim robofly; flapsim robofly --sweep; flapsim robofly --wake-log --wake first-round; '
                              'flapsim robofly --cycles 2 --video out/robofly.mp4')
    r.add_argument("--timing", choices=sorted(ROTATION_TIMINGS), default="advanced",
                   help="rotation timing of Sane & Dickinson 2001 (default: advanced, as the paper's data)")
    r.add_argument("--cycles", type=float, default=None,
                   help="wingbeats to fly (default: until the per-cycle means settle to 0.5 %%, at least the paper's "
                        "4 and at most 40; a run that does not settle exits 1)")
    r.add_argument("--sweep", action="store_true",
                   help="the validation across kinematics: the seven Sane & Dickinson 2001 rotation timings, stroke "
                        "amplitude 60 and 180 deg, and the steady revolving wing against Sane & Dickinson's fits")
    r.add_argument("--wake-log", action="store_true",
                   help="instrument the returning wake of the full model per stroke (u_i, filament heights and "
                        "strengths, induced velocity, Küssner lift); 16 cycles unless --cycles")
    r.add_argument("--wake", choices=["default", "literal", "first-round"], default="default",
                   help="with --wake-log: flapsim's wake, the paper's literal one-way wake, or the first round's "
                        "drifting one (wakeless shedding, eq. 118 from the model's lift)")
    r.add_argument("--sensitivity", action="store_true",
                   help="how the periodic-state mean lift and drag move with each approximate input")
    r.add_argument("--timestep", type=float, default=None, help="MuJoCo timestep, s (default: the model's 6 ms)")
    r.add_argument("--start-phase", type=float, default=0.0,
                   help="cycle fraction at which the run starts, the wing moving on the pattern (default 0: at the "
                        "rear reversal, at rest; 0.1: an impulsive start in translation, which the Wagner function "
                        "suppresses in the first stroke)")
    r.add_argument("--compare", choices=["mujoco-fluid"], default=None,
                   help="also fly the wing with MuJoCo's built-in ellipsoid fluid model instead of flapsim")
    r.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    r.add_argument("--out", default="out/robofly", help="folder for the traces (NPZ) and figure (PNG)")
    r.add_argument("--rrd", default=None, help="write a Rerun recording of the full-model run to this .rrd file")
    r.add_argument("--rrd-every", type=int, default=1,
                   help="log every N-th step to the recording (reversals are always logged; default 1)")
    r.add_argument("--strip-arrows", action="store_true", help="draw one force arrow per strip in the recording")
    r.add_argument("--video", default=None, help="write an MP4 video of the full-model run (MuJoCo's offscreen "
                   "renderer, the model's side camera; headless: MUJOCO_GL=egl is set when there is no display)")
    r.add_argument("--video-slowdown", type=float, default=0.25,
                   help="how many times slower than real time the video plays (below 1: faster; the 5.95 s "
                        "wingbeat then lasts 5.95 N s)")
    r.set_defaults(func=cmd_robofly)
    h = sub.add_parser("hover", help="fly a hover scenario of the hummingbird robot in closed loop", formatter_class=_Help,
                       epilog='examples: flapsim hover; flapsim hover tilt --json; flapsim hover push --variant actuated --controller lqr; flapsim hover --seconds 1 --video out/hover.mp4')
    h.add_argument("scenario", nargs="?", default="hover",
                   help="scenario name (hover, step, tilt, push, gust, open_loop, hover_passive) or a .toml path")
    h.add_argument("--seconds", type=float, default=None, help="simulated time, s (default: the scenario's)")
    h.add_argument("--json", action="store_true", help="print one JSON object with the summary")
    h.add_argument("--rrd", default=None, help="write a Rerun recording of the run to this .rrd file")
    h.add_argument("--rrd-every", type=int, default=None,
                   help="with --rrd: log every N-th step (default: the scenario's rrd_every, 10)")
    h.add_argument("--plot", default=None, help="write a figure of the run (position, attitude, command against "
                   "time) to this .png/.pdf/.svg file (needs matplotlib)")
    h.add_argument("--video", default=None, help="write an MP4 video of the flight (MuJoCo's offscreen renderer, "
                   "the model's tracking camera; headless: MUJOCO_GL=egl is set when there is no display)")
    h.add_argument("--video-slowdown", type=float, default=10.0,
                   help="how many times slower than real time the video plays (the wingbeat at 34/N Hz)")
    h.add_argument("--variant", choices=["robot", "actuated", "passive"], default=None,
                   help="the vehicle (default: the scenario's variant, the robot unless it says otherwise); actuated "
                        "and passive are the idealised servo-driven vehicles")
    h.add_argument("--controller", choices=["cascaded", "lqr"], default=None,
                   help="the controller (default: the scenario's controller_kind; auto: lqr on the robot behind its own sensors, cascaded otherwise)")
    h.set_defaults(func=cmd_hover)
    v = sub.add_parser("view", help="fly a hover scenario in MuJoCo's passive viewer (needs a display)",
                       formatter_class=_Help,
                       epilog="examples: flapsim view; flapsim view tilt --slowdown 20; flapsim view push --variant actuated")
    v.add_argument("scenario", nargs="?", default="hover",
                   help="scenario name (hover, step, tilt, push, gust, open_loop, hover_passive) or a .toml path")
    v.add_argument("--seconds", type=float, default=None, help="simulated time, s (default: the scenario's)")
    v.add_argument("--slowdown", type=float, default=10.0,
                   help="how many times slower than real time it plays (the 34 Hz wingbeat at 34/N Hz; 1: real time)")
    v.add_argument("--variant", choices=["robot", "actuated", "passive"], default=None,
                   help="the vehicle (default: the scenario's variant)")
    v.add_argument("--controller", choices=["cascaded", "lqr"], default=None,
                   help="the controller (default: the scenario's controller_kind)")
    v.set_defaults(func=cmd_view)
    mo = sub.add_parser("modes", help="linearise hover from full simulations (about the trim, or with --from orbit about the robot's orbit); print the modes", formatter_class=_Help,
                       epilog='examples: flapsim modes; flapsim modes --from orbit --beats 3; flapsim modes --variant actuated --json')
    mo.add_argument("--variant", choices=["robot", "actuated", "passive"], default="robot",
                    help="the robot as built (default), or an idealised servo-driven variant")
    mo.add_argument("--beats", type=int, default=1, help="wingbeats per identification run (default 1)")
    mo.add_argument("--from", dest="about", choices=["held", "orbit"], default="held",
                    help="identification runs released from the held body at the trim (default: what the LQR is "
                         "designed on), or started on the robot's orbit")
    mo.add_argument("--json", action="store_true", help="print A, B (with units), the modes and the trim as JSON")
    mo.set_defaults(func=cmd_modes)
    t = sub.add_parser("tune", help="search hover-controller gains over disturbance cases, in parallel", formatter_class=_Help,
                       epilog='examples: flapsim tune --cases tilt:0,push:1 --out out/tuned.toml; flapsim hover out/tuned.toml')
    t.add_argument("--cases", default="tilt:0,tilt:1,push:0,push:1",
                   help="SCENARIO:SEED,... (the seed draws the disturbance's direction and the sensor noise)")
    t.add_argument("--controller", choices=["auto", "cascaded", "lqr"], default="auto",
                   help="which gains to tune (auto: the controller the cases' scenarios fly: LQR weights on the robot)")
    t.add_argument("--start", default=None, help="starting gains NAME=VALUE,... (default: the defaults)")
    t.add_argument("--generations", type=int, default=4, help="generations of the cross-entropy search")
    t.add_argument("--population", type=int, default=8, help="candidates per generation")
    t.add_argument("--seconds", type=float, default=1.5, help="simulated seconds per rollout")
    t.add_argument("--seed", type=int, default=0, help="seed of the search")
    t.add_argument("--verify-seconds", type=float, default=6.0,
                   help="simulated seconds of the rollouts that verify the best candidates and the starting gains "
                        "on every case before one is kept (0: keep the search's best unverified)")
    t.add_argument("--verify-top", type=int, default=3, help="how many of the search's best candidates are verified")
    t.add_argument("--effort-weight", type=float, default=1.0, help="weight of the command effort in the cost")
    t.add_argument("--workers", type=int, default=2, help="local processes (or CPUs of a local Ray instance)")
    t.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the rollouts on a Ray cluster at ADDRESS ('local': start one on loopback)")
    t.add_argument("--out", default=None,
                   help="write the best gains as a scenario file here (checked before the search; default: not saved)")
    t.add_argument("--force", action="store_true", help="replace an existing --out file")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=cmd_tune)
    b = sub.add_parser("bench", help="time the aerodynamics per step next to bare MuJoCo, side by side", formatter_class=_Help,
                       epilog='examples: flapsim bench; flapsim bench --quick --json')
    b.add_argument("--repeats", type=int, default=9, help="interleaved repetitions, medians reported (default 9)")
    b.add_argument("--steps", type=int, default=2000, help="timed steps per case and repetition (default 2000)")
    b.add_argument("--quick", action="store_true", help="tiny runs that only check the benchmark works (CI)")
    b.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    b.set_defaults(func=cmd_bench)
    args = p.parse_args(argv)
    cyc = getattr(args, "cycles", None)
    if cyc is not None and (not math.isfinite(cyc) or cyc < 1):
        p.error(f"--cycles must be a number >= 1 (the figures are the last whole cycle's means), got {cyc:g}")
    if not -1.0 <= getattr(args, "start_phase", 0.0) <= 1.0:
        p.error("--start-phase must lie in [-1, 1] (cycles)")
    if (getattr(args, "rrd_every", 1) or 1) < 1:
        p.error("--rrd-every must be an integer >= 1")
    if getattr(args, "timestep", None) is not None and not (math.isfinite(args.timestep) and args.timestep > 0):
        p.error("--timestep must be a finite positive number of seconds")
    import signal
    import threading

    prev = None
    if threading.current_thread() is threading.main_thread():
        prev = signal.signal(signal.SIGTERM, _terminate)
    try:
        return args.func(args)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: what was finished is kept, one line says so
        print("flapsim: interrupted; recordings and files written so far are kept", file=sys.stderr)
        return 130
    finally:
        if prev is not None:
            signal.signal(signal.SIGTERM, prev)


if __name__ == "__main__":
    sys.exit(main())
