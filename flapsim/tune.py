"""``flapsim tune``: search hover-controller gains that minimise a cost over disturbance cases.

A *case* is a scenario name and a seed (``push:3``): the seed draws the
disturbance's direction and size around the scenario's own (tilt axis and
angle, push direction) and the sensor noise, so that gains are not tuned to
one lucky disturbance.  One *rollout* flies one case with one candidate's
gains for ``seconds`` and scores it:

    J = (position error RMS / 2 cm)^2 + (tilt RMS / 10 deg)^2 + effort_weight * effort

where ``effort`` is the mean over control updates of the squared wingbeat
command change from the trim, each input scaled by its range; a run that
crashes, diverges or leaves a 0.5 m box scores ``1000 + 100 (1 - fraction of
the run flown)``.  A candidate's cost is the mean over the cases.

The search is a seeded cross-entropy method in the logarithm of the gains:
each generation draws ``population`` candidates around the current mean
(the first generation's first candidate is the starting gains: the cost
*before*), keeps the best quarter, and moves the mean and spread to them.
Rollouts are independent and run in parallel: on local processes (default)
or on a Ray cluster; each rollout is deterministic, results are gathered in
order, so the same seeds give the same result bit for bit on either backend.

Short rollouts do not see what grows slowly: on the robot, with its LQR
twice a wingbeat, the best weights of the default search over 1.5 s cases
rocked the case ``tilt:0``'s robot over 6 s (tilt RMS 16.2 deg against the
defaults' 4.3).  So the
search's answer is verified: the starting gains and the ``verify_top`` best
distinct candidates fly every case again for ``verify_seconds`` (default 6 s,
the length of ``flapsim hover``), are scored by the same cost over the longer
runs, and the lowest of those is the result's ``best``: the starting gains
themselves when no candidate does better over the longer runs.  The cost sees
a tumble or a run that leaves the box (1000 or more), but it weighs tilt by
its RMS, so a rocking that buys smaller position errors scores well (at twice
a wingbeat a search of the robot's cascaded gains over 4 s cases found gains
that rock nine of ten randomised robots by 10-34 deg in a 6 s hover, and
score 5.62 against the starting gains' 8.87 over 6 s, through their gusts'
smaller errors).  So the verification also refuses a candidate that, on any
case, rocks over the last half of its longer run by more than 5 deg (the
acceptance's tilt limit) and by 1 deg more than the starting gains do.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["Case", "TUNABLE", "rollout", "rollout_batch", "tune", "LocalBackend", "RayBackend", "parse_cases",
           "write_scenario"]

#: Gains searched, per controller kind: (name, lower bound, upper bound) in the gains' own units.
TUNABLE = {
    "cascaded": (("position_hz", 0.1, 5.0), ("position_damping", 0.3, 3.0), ("position_integral_hz", 0.01, 1.0),
                 ("altitude_hz", 0.2, 6.0), ("attitude_hz", 0.5, 15.0), ("attitude_damping", 0.3, 3.0)),
    "lqr": (("position_m", 0.003, 0.3), ("velocity_m_s", 0.01, 1.0), ("angle_rad", 0.01, 1.0),
            ("rate_rad_s", 0.1, 20.0), ("integral_m_s", 0.001, 0.2), ("input_fraction", 0.005, 0.5)),
}
SCENARIOS = ("tilt", "push", "gust", "step", "hover")


@dataclasses.dataclass(frozen=True)
class Case:
    """One disturbance case: a scenario (name or path) and a seed."""

    scenario: str
    seed: int = 0

    def __str__(self) -> str:
        return f"{self.scenario}:{self.seed}"


def parse_cases(text: str) -> list[Case]:
    """``"tilt:0,push:1"`` -> cases; raises ``ValueError`` naming a bad entry."""
    out = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        name, _, seed = item.partition(":")
        if not name:
            raise ValueError(f"case {item!r}: expected SCENARIO or SCENARIO:SEED")
        try:
            s = int(seed) if seed else 0
        except ValueError:
            raise ValueError(f"case {item!r}: the seed must be an integer >= 0") from None
        if s < 0:
            raise ValueError(f"case {item!r}: the seed must be an integer >= 0")
        out.append(Case(name, s))
    if not out:
        raise ValueError("no cases given")
    return out


def _case_scenario(case: Case):
    """The scenario of a case: the file's, with the disturbance and the sensor noise drawn from the seed."""
    from . import scenario as scenario_mod

    sc = scenario_mod.load(case.scenario)
    rng = np.random.default_rng(case.seed)
    changes = {"seed": case.seed, "position_noise_m": max(sc.position_noise_m, 0.001),
               "gyro_noise_rad_s": max(sc.gyro_noise_rad_s, 0.02)}
    if sc.variant == "robot":  # each case flies its own robot, drawn from the build-to-build spread by the seed
        changes["randomize_vehicle"] = True
    if case.seed:
        tilt = float(np.linalg.norm(sc.start_rpy_deg[:2]))
        if tilt > 0:  # the same tilt magnitude (+-25 %) about a random horizontal axis
            a, k = rng.uniform(0, 2 * math.pi), rng.uniform(0.75, 1.25)
            changes["start_rpy_deg"] = (tilt * k * math.cos(a), tilt * k * math.sin(a), sc.start_rpy_deg[2])
        events = []
        for ev in sc.events:
            ev = dict(ev)
            if ev["kind"] == "push":  # the same speed in a random horizontal direction
                v = np.asarray(ev["velocity"], dtype=float)
                speed, a = float(np.linalg.norm(v[:2])), rng.uniform(0, 2 * math.pi)
                ev["velocity"] = np.array([speed * math.cos(a), speed * math.sin(a), v[2]])
            events.append(ev)
        changes["events"] = tuple(events)
    return dataclasses.replace(sc, **changes)


def rollout(job: tuple) -> dict:
    """Fly one case with one candidate's gains; return its cost terms.  ``job = (kind, gains, case, seconds,
    effort_weight)``.  Top level and pure, so that process pools and Ray can ship it."""
    kind, gains, case, seconds, effort_weight = job
    from .hover import sim
    sc = _case_scenario(case)
    sc = dataclasses.replace(sc, controller_kind=kind, **({"lqr": dict(gains)} if kind == "lqr"
                                                           else {"gains": {**sc.gains, **dict(gains)}}))
    from .coupling.session import SimulationDivergedError

    try:
        res = sim.run(sc, seconds=seconds)
    except (FloatingPointError, ValueError, SimulationDivergedError) as exc:
        # (a candidate whose gains make MuJoCo reset a diverged simulation, or the loads blow up, scores as the
        # worst; it must not end the search)
        return {"cost": 1100.0, "failed": f"{type(exc).__name__}: {exc}"}
    err = np.linalg.norm(res.position - res.setpoint, axis=1)
    bad = np.flatnonzero((err > 0.5) | (res.tilt_deg > 90.0) | (res.position[:, 2] < 0.02))
    if bad.size:
        flown = bad[0] / max(len(err), 1)
        return {"cost": 1000.0 + 100.0 * (1.0 - flown), "failed": f"left the box at t = {res.t[bad[0]]:.3f} s"}
    limits = res.command_limits
    span = np.array([hi - lo for lo, hi in limits.values()])
    t0 = np.array([res.summary["trim"][n] for n in limits])
    effort = float(np.mean(np.sum(((res.commands - t0) / span) ** 2, axis=1)))
    rms = float(np.sqrt(np.mean(err ** 2)))
    # RMS, not max: the max is the start's own tilt in a tilt case and would hide a sustained rocking
    tilt = float(np.sqrt(np.mean(res.tilt_deg ** 2)))
    cost = (rms / 0.02) ** 2 + (tilt / 10.0) ** 2 + effort_weight * effort
    return {"cost": cost, "position_rms_m": rms, "tilt_rms_deg": tilt, "effort": effort,
            "late_rocking_deg": _late_rocking_deg(res)}


def _late_rocking_deg(res) -> float:
    """The largest angle, deg, between the body's z axis and its mean direction over the second half of a run
    (``max_rocking_deg`` of :func:`flapsim.hover.sim.run`'s summary, over the run's last half: after the cases'
    disturbances, where a sustained or growing rocking shows)."""
    from .hover.sim import _attitude_spread

    if len(res.t) < 2:
        return 0.0
    late = res.t >= res.t[0] + 0.5 * (res.t[-1] - res.t[0])
    return float(_attitude_spread(res.up[late])["max_rocking_deg"] or 0.0)


def rollout_batch(jobs: list) -> list:
    """:func:`rollout` of each job, one after another in this process, results in order: what one Ray task runs
    (the batch ships once, and its worker's trim cache is warmed once for all its jobs)."""
    return [rollout(j) for j in jobs]


class LocalBackend:
    """Rollouts on ``workers`` local processes (spawned: nothing shared; each keeps its trim cache)."""

    name = "local"

    def __init__(self, workers: int = 2):
        import concurrent.futures
        import multiprocessing as mp

        self.workers = max(1, int(workers))
        self._pool = concurrent.futures.ProcessPoolExecutor(self.workers, mp_context=mp.get_context("spawn"))

    def map(self, fn, jobs):
        return list(self._pool.map(fn, jobs))

    def close(self) -> None:
        self._pool.shutdown()


class RayBackend:
    """Rollouts as Ray tasks, shipped in batches.  ``address``: a cluster's (``ray://host:10001`` or
    ``host:6379``), or ``"local"`` to start a Ray instance on this machine's loopback with ``workers`` CPUs.
    ``batch``: rollouts per Ray task (each task runs :func:`rollout_batch`); None (default): as many as gives
    about two tasks per CPU of the cluster, so that a slow batch does not hold the others up.  flapsim must be
    installed on every node (the same version).  ``last_batches``: the batch sizes of the last :meth:`map`."""

    name = "ray"

    def __init__(self, address: str = "local", workers: int = 2, batch: int | None = None):
        if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
            raise ValueError(f"batch (rollouts per Ray task) must be an integer >= 1 or None, got {batch!r}")
        self.batch = batch
        self.last_batches: list[int] = []
        try:
            import ray
        except ImportError:
            raise ImportError("the Ray backend needs Ray: pip install 'flapsim[cluster]'") from None
        self._ray = ray
        if not ray.is_initialized():
            if address == "local":
                ray.init(num_cpus=max(1, int(workers)), include_dashboard=False, _node_ip_address="127.0.0.1",
                         log_to_driver=False, configure_logging=False)
            else:
                ray.init(address=address, log_to_driver=False)
        self._remote = ray.remote(rollout_batch)

    def map(self, fn, jobs):
        if fn is not rollout:
            raise ValueError("RayBackend runs flapsim.tune.rollout only")
        jobs = list(jobs)
        size = self.batch
        if size is None:
            cpus = max(1, int(self._ray.cluster_resources().get("CPU", 1)))
            size = max(1, math.ceil(len(jobs) / (2 * cpus)))
        chunks = [jobs[i:i + size] for i in range(0, len(jobs), size)]
        self.last_batches = [len(c) for c in chunks]
        return [r for part in self._ray.get([self._remote.remote(c) for c in chunks]) for r in part]

    def close(self) -> None:
        self._ray.shutdown()


def _bounds(kind):
    names = tuple(n for n, _, _ in TUNABLE[kind])
    lo = np.log([lo for _, lo, _ in TUNABLE[kind]])
    hi = np.log([hi for _, _, hi in TUNABLE[kind]])
    return names, lo, hi


def _defaults(kind, variant: str = "robot") -> dict:
    """The gains a search starts from: the controller's defaults for the cases' vehicle (the cascaded
    controller's per variant, :meth:`HoverGains.for_variant`; it started from the idealised variants' before;
    the LQR's per variant too, :meth:`LQRWeights.for_variant`).
    With cases on several vehicles, the first case's."""
    from .hover.control import HoverGains
    from .hover.linear import LQRWeights

    d = dataclasses.asdict(HoverGains.for_variant(variant) if kind == "cascaded" else LQRWeights.for_variant(variant))
    return {n: float(d[n]) for n, _, _ in TUNABLE[kind]}


def tune(cases, *, kind: str = "cascaded", start: dict | None = None, generations: int = 4, population: int = 8,
         seconds: float = 1.5, seed: int = 0, effort_weight: float = 1.0, verify_seconds: float = 6.0,
         verify_top: int = 3, backend=None, progress=None) -> dict:
    """Run the search and verify its best candidates (see the module docstring).

    ``seconds``: simulated seconds per search rollout, s.  ``verify_seconds``: simulated seconds per
    verification rollout, s (0, or a value not longer than ``seconds``: no verification, and the search's best
    is the result).  ``verify_top``: at most how many of the search's best distinct candidates are verified,
    besides the starting gains.  Returns the best gains (``best``: gains, search cost ``cost``, ``generation``,
    and ``verified_cost`` where verified), the costs before, the search's own best (``search_best``), the
    verification (``verification``: its seconds and each verified candidate's costs; None where skipped) and
    the history."""
    if kind not in TUNABLE:
        raise ValueError(f"kind must be one of {sorted(TUNABLE)}, got {kind!r}")
    for name, v in (("generations", generations), ("population", population)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    if not (math.isfinite(seconds) and 0 < seconds <= 60):
        raise ValueError(f"seconds must lie in (0, 60], got {seconds!r}")
    if isinstance(verify_seconds, bool) or not (isinstance(verify_seconds, (int, float)) and math.isfinite(verify_seconds)
                                                and 0 <= verify_seconds <= 60):
        raise ValueError(f"verify_seconds must lie in [0, 60] (0: no verification), got {verify_seconds!r}")
    if isinstance(verify_top, bool) or not isinstance(verify_top, int) or verify_top < 1:
        raise ValueError(f"verify_top must be an integer >= 1, got {verify_top!r}")
    cases = list(cases)
    scenarios = [_case_scenario(case) for case in cases]  # every case must load before any simulation work
    names, lo, hi = _bounds(kind)
    x0 = _defaults(kind, scenarios[0].variant if scenarios else "robot")
    if start:
        unknown = sorted(set(start) - set(names))
        if unknown:
            raise ValueError(f"unknown gain(s) {unknown} for the {kind} controller; tunable: {list(names)}")
        x0.update({k: float(v) for k, v in start.items()})
    mean = np.clip(np.log([x0[n] for n in names]), lo, hi)
    std = np.full(len(names), 0.35)
    rng = np.random.default_rng(seed)
    own = backend is None
    backend = backend or LocalBackend()
    say = progress or (lambda msg: None)
    history, best = [], None
    seen = {}  # every distinct candidate flown: gains (as a tuple) -> (search cost, generation)
    n_elite = max(1, population // 4)
    t_start = time.perf_counter()
    try:
        for g in range(generations):
            cands = np.clip(mean + std * rng.standard_normal((population, len(names))), lo, hi)
            if g == 0:
                cands[0] = mean  # the starting gains: the cost before
            gains = [dict(zip(names, np.exp(c).round(6).tolist(), strict=True)) for c in cands]
            jobs = [(kind, tuple(gs.items()), case, seconds, effort_weight) for gs in gains for case in cases]
            results = backend.map(rollout, jobs)
            costs = np.array([np.mean([r["cost"] for r in results[i * len(cases):(i + 1) * len(cases)]])
                              for i in range(population)])
            order = np.argsort(costs, kind="stable")
            for i in order:
                seen.setdefault(tuple(gains[i].items()), (float(costs[i]), g))
            if g == 0:
                before = {"gains": gains[0], "cost": float(costs[0])}
            if best is None or costs[order[0]] < best["cost"]:
                best = {"gains": gains[order[0]], "cost": float(costs[order[0]]), "generation": g}
            elite = np.log([[gains[i][n] for n in names] for i in order[:n_elite]])
            mean = elite.mean(axis=0)
            std = np.maximum(elite.std(axis=0), 0.05) if n_elite > 1 else std * 0.7
            history.append({"generation": g, "best_cost": float(costs[order[0]]), "mean_cost": float(np.mean(costs)),
                            "rollouts": len(jobs)})
            say(f"tune: generation {g + 1}/{generations}: best {costs[order[0]]:.4f}, best so far {best['cost']:.4f}"
                f" ({len(jobs)} rollouts, {time.perf_counter() - t_start:.0f} s)")
        search_best, verification = best, None
        if verify_seconds > seconds:
            try:
                best, verification = _verify(backend, kind, cases, before, seen, verify_seconds, verify_top,
                                             effort_weight, say, t_start)
            except Exception as exc:  # (a lost worker, say: the finished search is kept, unverified, and says so)
                verification = {"seconds": verify_seconds, "error": f"{type(exc).__name__}: {exc}", "candidates": [],
                                "chosen": None}
                say(f"tune: the verification failed ({verification['error']}); the search's best is kept unverified")
        elif verify_seconds > 0:
            say(f"tune: no verification: verify_seconds ({verify_seconds:g} s) is not longer than the search's "
                f"rollouts ({seconds:g} s)")
    finally:
        if own:
            backend.close()
    return {"kind": kind, "cases": [str(c) for c in cases], "seconds": seconds, "seed": seed,
            "generations": generations, "population": population, "backend": backend.name,
            "before": before, "best": best, "search_best": search_best, "verification": verification,
            "history": history, "wall_s": time.perf_counter() - t_start}


#: The verification refuses a candidate that rocks by more than this over the last half of a case's longer run,
#: deg (the acceptance's tilt limit), where the starting gains rock less (ROCK_MARGIN_DEG below their own).
ROCK_LIMIT_DEG = 5.0
ROCK_MARGIN_DEG = 1.0


def _verify(backend, kind, cases, before, seen, seconds, top, effort_weight, say, t_start):
    """Fly the starting gains and the ``top`` best distinct candidates of the search over every case for
    ``seconds``; return the one with the lowest mean cost over those longer runs (the starting gains on a tie)
    as the result's ``best``, and the verification's record.  A candidate is refused, whatever its cost, if on
    any case it rocks over the run's last half by more than :data:`ROCK_LIMIT_DEG` and by more than
    :data:`ROCK_MARGIN_DEG` beyond the starting gains on that case: the cost weighs tilt by its RMS, and
    gains that rock a robot by 14-20 deg scored lower than the starting gains through smaller position
    errors."""
    start_key = tuple(before["gains"].items())
    ranked = sorted((v[0], i, k) for i, (k, v) in enumerate(seen.items()) if k != start_key)[:top]
    keys = [start_key] + [k for _, _, k in ranked]
    jobs = [(kind, k, case, seconds, effort_weight) for k in keys for case in cases]
    results = backend.map(rollout, jobs)
    n = len(cases)
    rows = []
    start_rock = [r.get("late_rocking_deg") for r in results[:n]]
    for j, k in enumerate(keys):
        rs = results[j * n:(j + 1) * n]
        cost, generation = seen[k]  # (the starting gains too: the first generation's first candidate)
        rock = [r.get("late_rocking_deg") for r in rs]
        refused = None
        if j:
            for c, r0, r1 in zip(cases, start_rock, rock, strict=True):
                if r1 is not None and r1 > ROCK_LIMIT_DEG and (r0 is None or r1 > r0 + ROCK_MARGIN_DEG):
                    refused = (f"rocks by {r1:.1f} deg on {c} over the last half of {seconds:g} s "
                               f"(the starting gains: {'-' if r0 is None else f'{r0:.1f}'} deg)")
                    break
        verified = float(np.mean([r["cost"] for r in rs]))
        if j and refused is None and not math.isfinite(verified):
            refused = "has a cost that is not a finite number over the longer runs"
        rows.append({"gains": dict(k), "cost": cost, "generation": generation,
                     "verified_cost": verified, "late_rocking_deg": rock,
                     "refused": refused,
                     "failed": [f"{c}: {r['failed']}" for c, r in zip(cases, rs, strict=True) if "failed" in r]})
    chosen = min((j for j in range(len(rows)) if rows[j]["refused"] is None),
                 key=lambda j: (rows[j]["verified_cost"], j))
    say(f"tune: verified the starting gains and {f'the {len(keys) - 1} best candidates' if len(keys) > 1 else 'no other candidate (the search flew none)'} over {seconds:g} s: "
        + ", ".join(f"{r['cost']:.4f} -> {r['verified_cost']:.4f}" + (" (refused: rocks)" if r["refused"] else "")
                    for r in rows)
        + f"; kept {'the starting gains' if chosen == 0 else f'candidate {chosen}'}"
          f" ({len(jobs)} rollouts, {time.perf_counter() - t_start:.0f} s)")
    best = {k: rows[chosen][k] for k in ("gains", "cost", "generation", "verified_cost", "failed")}
    return best, {"seconds": seconds, "candidates": rows, "chosen": chosen}


# ---- scenario output ---------------------------------------------------------------------------------------
def _toml_value(v) -> str:
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"cannot write the non-finite number {v!r} to a scenario file")
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # a TOML basic string: JSON's escapes are TOML's too
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x.item() if hasattr(x, "item") else x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def write_scenario(path, base: str, result: dict) -> Path:
    """A scenario file: the base scenario's table with the tuned gains as its controller; returns its path."""
    import tomllib

    from . import scenario as scenario_mod

    src = Path(base) if Path(base).suffix else scenario_mod.SCENARIOS_DIR / f"{base}.toml"
    data = tomllib.loads(src.read_text())
    kind = result["kind"]
    data["name"] = f"{data.get('name', src.stem)}_tuned"
    over = f" over {result['seconds']:g} s" if "seconds" in result else ""
    data["description"] = (f"{data.get('description', '')} Gains from flapsim tune over {', '.join(result['cases'])} "
                           f"(cost{over} {result['before']['cost']:.4g} -> "
                           f"{result['best']['cost']:.4g}"
                           + (f"; verified over {result['verification']['seconds']:g} s "
                              f"{result['verification']['candidates'][0]['verified_cost']:.4g} -> "
                              f"{result['best']['verified_cost']:.4g}"
                              if (result.get("verification") or {}).get("candidates") else "")
                           + ").").strip()
    data["controller_kind"] = kind
    table = "lqr" if kind == "lqr" else "controller"
    data[table] = {**data.get(table, {}), **result["best"]["gains"]}
    lines, tables, arrays = [], [], []
    for k, v in data.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            arrays.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in tables:
        lines += ["", f"[{k}]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    for k, rows in arrays:
        for row in rows:
            lines += ["", f"[[{k}]]"] + [f"{kk} = {_toml_value(vv)}" for kk, vv in row.items()]
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    text = "\n".join(lines) + "\n"
    tomllib.loads(text)  # what is written must read back
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")  # atomic: a reader sees the old file or the new one
    try:
        tmp.write_text(text)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    scenario_mod.load(out)  # what we wrote must load
    return out


def main(args) -> int:
    import json

    try:
        cases = parse_cases(args.cases)
    except ValueError as exc:
        print(f"flapsim tune: {exc}", file=sys.stderr)
        return 2
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    if args.controller == "auto":  # the controller the cases' scenarios fly (LQR on the robot)
        from . import scenario as scenario_mod

        try:
            kinds = {scenario_mod.load(c.scenario).controller for c in cases}
        except scenario_mod.ScenarioError as exc:
            print(f"flapsim tune: {exc}", file=sys.stderr)
            return 2
        if len(kinds) != 1:
            print(f"flapsim tune: the cases fly different controllers ({', '.join(sorted(kinds))}); give "
                  "--controller cascaded or lqr", file=sys.stderr)
            return 2
        args.controller = kinds.pop()
    start = {}
    for item in (t.strip() for t in (args.start or "").split(",")):
        if item:
            k, _, v = item.partition("=")
            try:
                start[k.strip()] = float(v)
            except ValueError:
                print(f"flapsim tune: --start {item!r}: expected NAME=NUMBER", file=sys.stderr)
                return 2
            if not (math.isfinite(start[k.strip()]) and start[k.strip()] > 0):
                print(f"flapsim tune: --start {item!r}: a gain must be a finite number > 0", file=sys.stderr)
                return 2
    if not (math.isfinite(args.effort_weight) and args.effort_weight >= 0):
        print(f"flapsim tune: --effort-weight must be a finite number >= 0, got {args.effort_weight!r}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        print(f"flapsim tune: --seconds must be a finite number > 0, got {args.seconds!r}", file=sys.stderr)
        return 2
    if not (math.isfinite(args.verify_seconds) and 0 <= args.verify_seconds <= 60):
        print(f"flapsim tune: --verify-seconds must lie in [0, 60] (0: no verification), got {args.verify_seconds!r}",
              file=sys.stderr)
        return 2
    if args.verify_top < 1:
        print(f"flapsim tune: --verify-top must be an integer >= 1, got {args.verify_top!r}", file=sys.stderr)
        return 2
    out_path = Path(args.out) if args.out else None
    if out_path is not None:  # checked before the search, not after it
        from .cli import _writable_dir

        why = (f"{out_path} is a folder" if out_path.is_dir() else _writable_dir(out_path.parent))
        if why:
            print(f"flapsim tune: --out {args.out}: {why}", file=sys.stderr)
            return 2
        if out_path.exists() and not args.force:
            print(f"flapsim tune: --out {args.out} exists; give --force to replace it, or another path",
                  file=sys.stderr)
            return 2
    backend = RayBackend(args.ray, args.workers) if args.ray else LocalBackend(args.workers)
    try:
        r = tune(cases, kind=args.controller, start=start, generations=args.generations, population=args.population,
                 seconds=args.seconds, seed=args.seed, effort_weight=args.effort_weight,
                 verify_seconds=args.verify_seconds, verify_top=args.verify_top, backend=backend, progress=say)
    except ValueError as exc:
        print(f"flapsim tune: {exc}", file=sys.stderr)
        return 2
    finally:
        backend.close()
    write_error = None
    if out_path is not None:
        try:
            r["scenario_file"] = str(write_scenario(out_path, cases[0].scenario, r))
        except (OSError, ValueError) as exc:  # the search is not lost: the result is still printed
            write_error = f"could not write {out_path}: {exc}"
            r["scenario_file"] = None
            r["write_error"] = write_error
    if args.json:
        print(json.dumps(r, indent=2, allow_nan=False))
        if write_error:
            print(f"flapsim tune: {write_error}", file=sys.stderr)
        return 1 if write_error else 0
    print(f"tuned the {r['kind']} controller over {', '.join(r['cases'])} ({r['seconds']:g} s each), "
          f"{r['generations']} generations x {r['population']} candidates on {r['backend']}, {r['wall_s']:.0f} s")
    v = r.get("verification")
    if not v or v.get("error"):
        print(f"cost before: {r['before']['cost']:.4f}   after: {r['best']['cost']:.4f}")
        if v:
            print(f"flapsim tune: the verification failed ({v['error']}): these gains are the search's best, "
                  "unverified", file=sys.stderr)
        elif args.verify_seconds > 0:
            print(f"(not verified: --verify-seconds {args.verify_seconds:g} is not longer than --seconds "
                  f"{args.seconds:g})")
    else:
        rows, chosen, sb = v["candidates"], v["chosen"], r["search_best"]
        print(f"cost over {r['seconds']:g} s: before {r['before']['cost']:.4f}, the search's best {sb['cost']:.4f}")
        print(f"verified over {v['seconds']:g} s: before {rows[0]['verified_cost']:.4f}; "
              + ("its best candidates " + ", ".join(f"{c['cost']:.4f} -> {c['verified_cost']:.4f}" for c in rows[1:])
                 if len(rows) > 1 else "no other candidate"))
        for c in rows[1:]:
            if c.get("refused"):
                print(f"refused the one with cost {c['cost']:.4f} over {r['seconds']:g} s: it {c['refused']}")
        if chosen == 0:
            print(f"kept the starting gains: no candidate did better over {v['seconds']:g} s"
                  + (" without rocking" if any(c.get("refused") for c in rows) else ""))
        else:
            print(f"kept the one with cost {rows[chosen]['cost']:.4f} over {r['seconds']:g} s, "
                  f"{rows[chosen]['verified_cost']:.4f} over {v['seconds']:g} s "
                  f"(before: {rows[0]['verified_cost']:.4f})")
        if sb["gains"] != r["best"]["gains"]:
            print("(--verify-seconds 0 keeps the search's best unverified)")
        for f in rows[chosen]["failed"]:
            print(f"flapsim tune: the kept gains failed a longer run: {f}", file=sys.stderr)
    print("best gains: " + ", ".join(f"{k} = {v!r}" for k, v in r["best"]["gains"].items()))  # (all its digits)
    if write_error:
        print(f"flapsim tune: {write_error}", file=sys.stderr)
        return 1
    if out_path is not None:
        print(f"saved as a scenario: {r['scenario_file']} (flapsim hover {r['scenario_file']})")
    else:
        print("(not saved: give --out PATH to write the best gains as a scenario file)")
    return 0
