"""Tune the robot's LQR weights over two disturbance cases, then fly the tuned controller with a Rerun recording.

The same search as ``flapsim tune`` (a seeded cross-entropy method over the LQR's Bryson weights, each
candidate flown on every case, in parallel processes), kept short here; the tuned weights are saved as a
scenario file, flown on the `tilt` scenario, and recorded for Rerun's viewer.

    python examples/tune_and_record.py [--generations N] [--population N] [--out-dir DIR]

then ``rerun DIR/tilt_tuned.rrd`` (or open it at https://app.rerun.io).
"""

import argparse
from pathlib import Path

from flapsim import scenario, tune
from flapsim.hover import sim


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--generations", type=int, default=2)
    p.add_argument("--population", type=int, default=4, help="candidates per generation")
    p.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per rollout")
    p.add_argument("--verify-seconds", type=float, default=6.0,
                   help="simulated seconds of the rollouts that verify the best candidates before one is kept (0: none)")
    p.add_argument("--fly-seconds", type=float, default=None,
                   help="simulated seconds of the recorded flight (default: the scenario's, 2.5)")
    p.add_argument("--out-dir", default="out/example", help="where the scenario file and the recording go")
    args = p.parse_args(argv)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cases = tune.parse_cases("tilt:0,push:1")
    r = tune.tune(cases, kind="lqr", generations=args.generations, population=args.population,
                  seconds=args.seconds, verify_seconds=args.verify_seconds, backend=tune.LocalBackend(2),
                  progress=print)
    v = r["verification"]
    print(f"cost over {args.seconds:g} s {r['before']['cost']:.3f} -> {r['best']['cost']:.3f}"
          + (f" (verified over {v['seconds']:g} s {v['candidates'][0]['verified_cost']:.3f} -> "
             f"{r['best']['verified_cost']:.3f})" if v and v.get("candidates") else "") + f"; weights {r['best']['gains']}")
    path = tune.write_scenario(out / "tilt_tuned.toml", "tilt", r)
    res = sim.run(scenario.load(str(path)), seconds=args.fly_seconds, rrd=str(out / "tilt_tuned.rrd"))
    s = res.summary
    if s["position_rms_m"] is None:  # (a flight shorter than the scenario's settling time)
        figures = f"no settled window in {s['sim_s']:g} s"
    else:
        figures = f"position error RMS {100 * s['position_rms_m']:.2f} cm, max tilt {s['max_tilt_deg']:.1f} deg"
    print(f"tuned flight: {figures}; scenario {path}; recording {out / 'tilt_tuned.rrd'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
