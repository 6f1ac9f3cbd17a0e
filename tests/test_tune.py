"""flapsim tune: it lowers the cost on a small problem; local processes and Ray agree for the same seeds."""

import math
import tomllib

import pytest

from flapsim import scenario, tune

SMALL = dict(cases=[tune.Case("tilt", 0)], kind="cascaded", start={"attitude_hz": 1.5}, seconds=0.4, seed=3,
             verify_seconds=0.0)  # (the verification has its own test)


def test_cases_parse_and_bad_ones_are_named():
    assert tune.parse_cases("tilt:0, push:2,gust") == [tune.Case("tilt", 0), tune.Case("push", 2), tune.Case("gust", 0)]
    with pytest.raises(ValueError, match="'push:x'"):
        tune.parse_cases("tilt,push:x")
    with pytest.raises(ValueError, match="no cases"):
        tune.parse_cases(" , ")
    with pytest.raises(ValueError, match="unknown gain"):
        tune.tune([tune.Case("tilt")], start={"attitude_gain": 1.0}, backend=object())
    with pytest.raises(scenario.ScenarioError, match="no scenario file"):
        tune.tune([tune.Case("tilt"), tune.Case("windy_day")], backend=object())  # before any rollout


def test_a_seed_draws_a_different_disturbance_of_the_same_size():
    import numpy as np

    a, b = tune._case_scenario(tune.Case("push", 0)), tune._case_scenario(tune.Case("push", 5))
    va, vb = a.events[0]["velocity"], b.events[0]["velocity"]
    assert np.linalg.norm(va[:2]) == pytest.approx(np.linalg.norm(vb[:2]))
    assert not np.allclose(va, vb)
    assert b.seed == 5


def test_the_tuner_lowers_the_cost_and_saves_a_scenario_that_loads(tmp_path):
    backend = tune.LocalBackend(2)
    try:
        r = tune.tune(**SMALL, generations=2, population=4, backend=backend)
    finally:
        backend.close()
    assert r["before"]["gains"]["attitude_hz"] == pytest.approx(1.5)
    from flapsim.hover.control import HoverGains

    robot, generic = HoverGains.for_variant("robot"), HoverGains()
    assert robot.position_damping != generic.position_damping  # (so that the next line can tell them apart)
    assert r["before"]["gains"]["position_damping"] == pytest.approx(robot.position_damping)  # the cases' vehicle's
    assert r["best"]["cost"] < r["before"]["cost"]
    assert len(r["history"]) == 2 and r["history"][0]["rollouts"] == 4
    out = tune.write_scenario(tmp_path / "tuned.toml", "tilt", r)
    sc = scenario.load(out)
    assert sc.gains["attitude_hz"] == pytest.approx(r["best"]["gains"]["attitude_hz"])
    assert tomllib.loads(out.read_text())["controller_kind"] == "cascaded"
    assert sc.start_rpy_deg == scenario.load("tilt").start_rpy_deg  # the rest of the base scenario is kept


def test_local_and_ray_backends_give_the_same_result_for_the_same_seeds():
    pytest.importorskip("ray")
    local = tune.LocalBackend(2)
    try:
        a = tune.tune(**SMALL, generations=1, population=2, backend=local)
    finally:
        local.close()
    with pytest.raises(ValueError, match="batch"):
        tune.RayBackend("local", workers=2, batch=0)  # (refused before Ray starts)
    ray_backend = tune.RayBackend("local", workers=2, batch=2)  # a Ray instance on loopback; two rollouts a task
    try:
        b = tune.tune(**SMALL, generations=1, population=2, backend=ray_backend)
        shipped = ray_backend.last_batches
        ray_backend.batch = None  # the default: about two tasks per CPU (2 here)
        jobs = [("cascaded", {"attitude_hz": 1.5 + 0.1 * k}, tune.Case("tilt", 0), 0.05, 0.0) for k in range(5)]
        batched = ray_backend.map(tune.rollout, jobs)
        auto = ray_backend.last_batches
    finally:
        ray_backend.close()
    assert b["backend"] == "ray" and a["backend"] == "local"
    assert a["best"] == b["best"] and a["before"] == b["before"]  # bit for bit, the batches' results in order
    assert a["history"] == b["history"]
    assert shipped == [2]  # the generation's two rollouts went as one task
    assert auto == [2, 2, 1] and batched == [tune.rollout(j) for j in jobs]  # in order, as run one by one


def test_the_default_tunes_the_controller_the_cases_fly(monkeypatch, capsys, tmp_path):
    """--controller auto (the default): the robot's scenarios fly LQR, so its weights are searched; an idealised
    vehicle's scenario flies the cascaded controller; cases that disagree, or a case that names no scenario,
    are refused before any rollout."""
    from flapsim import tune as tune_mod
    from flapsim.cli import main
    from flapsim.paths import SCENARIOS_DIR

    actuated = tmp_path / "tilt_actuated.toml"
    actuated.write_text('variant = "actuated"\n' + (SCENARIOS_DIR / "tilt.toml").read_text())

    asked = []

    def fake(cases, *, kind, **kw):
        asked.append(kind)
        return {"kind": kind, "cases": [f"{c.scenario}:{c.seed}" for c in cases], "before": {"cost": 2.0},
                "best": {"cost": 1.0, "gains": {}}, "seconds": 1.0, "generations": 1, "population": 1,
                "backend": "local", "wall_s": 0.1}

    monkeypatch.setattr(tune_mod, "tune", fake)
    assert main(["tune", "--cases", "tilt:0,push:1", "--json"]) == 0
    assert main(["tune", "--cases", f"{actuated}:0", "--json"]) == 0
    assert asked == ["lqr", "cascaded"]
    assert main(["tune", "--cases", f"tilt:0,{actuated}:0"]) == 2
    assert "different controllers" in capsys.readouterr().err
    assert main(["tune", "--cases", "nosuch:0"]) == 2
    assert "no scenario file" in capsys.readouterr().err
    assert asked == ["lqr", "cascaded"]


def test_a_candidate_that_makes_mujoco_reset_scores_worst_and_the_search_goes_on(monkeypatch):
    """MuJoCo's auto-reset of a diverged simulation is a named error (SimulationDivergedError, a RuntimeError):
    in a search it is one bad candidate, not the end of the search (it was a traceback that lost the search)."""
    from flapsim.coupling.session import SimulationDivergedError
    from flapsim.hover import sim

    def diverges(*a, **k):
        raise SimulationDivergedError("MuJoCo reset the simulation after bad accelerations")

    monkeypatch.setattr(sim, "run", diverges)
    out = tune.rollout(("cascaded", {"attitude_hz": 99.0}, tune.Case("tilt", 0), 0.4, 1.0))
    assert out["cost"] == 1100.0 and "SimulationDivergedError" in out["failed"]


class _Landscape:
    """A backend whose rollouts cost a closed form of the gains instead of a flight: over short runs the cost
    falls towards attitude_hz = 5; over runs longer than ``edge_s``, gains above ``limit_hz`` (the edge of a slowly
    growing oscillation, as the robot's) add ``penalty``.  It records every job."""

    name = "landscape"

    def __init__(self, limit_hz=2.0, penalty=100.0, edge_s=1.0, rock_hz=math.inf):
        self.limit_hz, self.penalty, self.edge_s, self.rock_hz, self.jobs = limit_hz, penalty, edge_s, rock_hz, []

    def map(self, fn, jobs):
        out = []
        for kind, gains, case, seconds, effort_weight in jobs:
            self.jobs.append((dict(gains), seconds))
            a = dict(gains)["attitude_hz"]
            cost = 1.0 + (a - 5.0) ** 2 / 10.0
            if seconds > self.edge_s and a > self.limit_hz:
                cost += self.penalty
            # the rocking over a run's last half: 20 deg past rock_hz over longer runs, else 2 deg
            out.append({"cost": cost, "late_rocking_deg": 20.0 if seconds > self.edge_s and a > self.rock_hz else 2.0})
        return out

    def close(self):
        pass


def test_the_search_keeps_only_gains_that_hold_over_the_longer_verification():
    """The search's best over short rollouts lies past the edge that only longer runs see: the verification
    flies the starting gains and the best candidates for verify_seconds on every case and keeps the lowest over
    those runs; where no candidate is past the edge, the search's best is kept."""
    cases = [tune.Case("tilt", 0), tune.Case("tilt", 1)]
    kw = dict(kind="cascaded", start={"attitude_hz": 1.5}, seconds=0.5, seed=3, generations=3, population=6)
    edge = _Landscape()
    r = tune.tune(cases, **kw, verify_seconds=2.0, verify_top=3, backend=edge)
    assert r["search_best"]["gains"]["attitude_hz"] > 2.0  # the short runs' best is past the edge...
    assert r["best"]["gains"]["attitude_hz"] <= 2.0  # ...and is not what is kept
    v = r["verification"]
    assert v["seconds"] == 2.0 and len(v["candidates"]) == 4 and v["candidates"][0]["gains"] == r["before"]["gains"]
    long_jobs = [s for _, s in edge.jobs if s == 2.0]
    assert len(long_jobs) == 4 * len(cases) and len(edge.jobs) == 3 * 6 * len(cases) + 4 * len(cases)
    assert r["best"]["verified_cost"] == min(c["verified_cost"] for c in v["candidates"])
    for c in v["candidates"]:  # each verified cost is the closed form over the longer runs
        a = c["gains"]["attitude_hz"]
        assert c["verified_cost"] == pytest.approx(1.0 + (a - 5.0) ** 2 / 10.0 + (100.0 if a > 2.0 else 0.0))
    # no edge: the verification agrees with the search, whose best is kept
    flat = _Landscape(penalty=0.0)
    r2 = tune.tune(cases, **kw, verify_seconds=2.0, verify_top=3, backend=flat)
    assert r2["best"]["gains"] == r2["search_best"]["gains"] and r2["verification"]["chosen"] > 0
    # verification off, or not longer than the search's rollouts: the search's best, unverified
    for vs in (0.0, 0.5):
        r3 = tune.tune(cases, **kw, verify_seconds=vs, backend=_Landscape())
        assert r3["verification"] is None and r3["best"] == r3["search_best"] == r["search_best"]
    for bad, match in (({"verify_seconds": -1.0}, "verify_seconds"), ({"verify_seconds": float("nan")}, "verify_seconds"),
                       ({"verify_top": 0}, "verify_top")):
        with pytest.raises(ValueError, match=match):
            tune.tune(cases, **kw, backend=_Landscape(), **bad)


def test_the_command_prints_the_verification_and_the_gains_it_kept(monkeypatch, capsys):
    from flapsim.cli import main

    monkeypatch.setattr(tune, "LocalBackend", lambda workers: _Landscape())
    args = ["tune", "--cases", "tilt:0,tilt:1", "--controller", "cascaded", "--start", "attitude_hz=1.5",
            "--seconds", "0.5", "--generations", "3", "--population", "6", "--seed", "3"]
    assert main(args + ["--verify-seconds", "2"]) == 0
    out = capsys.readouterr().out
    assert "verified over 2 s" in out and "--verify-seconds 0 keeps the search's best" in out
    kept = float(out.split("attitude_hz = ")[1].split(",")[0])
    assert kept <= 2.0
    assert main(args + ["--verify-seconds", "0"]) == 0
    assert float(capsys.readouterr().out.split("attitude_hz = ")[1].split(",")[0]) > 2.0
    assert main(args + ["--verify-seconds", "0.4"]) == 0  # (not longer than --seconds: said, not silent)
    assert "(not verified: --verify-seconds 0.4 is not longer than --seconds 0.5)" in capsys.readouterr().out
    assert main(args + ["--verify-seconds", "-1"]) == 2
    assert "--verify-seconds must lie in [0, 60]" in capsys.readouterr().err


def test_the_verification_refuses_gains_that_rock_whatever_their_cost():
    """The cost weighs tilt by its RMS, so gains that rock a robot can score lower; the verification refuses a
    candidate that rocks by more than 5 deg over the last half of a longer run, where the starting gains rock
    less, and keeps the lowest cost among the rest (here the cost has no edge: only the rocking tells)."""
    cases = [tune.Case("tilt", 0), tune.Case("tilt", 1)]
    kw = dict(kind="cascaded", start={"attitude_hz": 1.5}, seconds=0.5, seed=3, generations=3, population=6)
    rocks = _Landscape(penalty=0.0, rock_hz=2.0)
    r = tune.tune(cases, **kw, verify_seconds=2.0, verify_top=3, backend=rocks)
    v = r["verification"]
    refused = [c for c in v["candidates"] if c["refused"]]
    assert refused and all(c["gains"]["attitude_hz"] > 2.0 for c in refused)
    assert all("rocks by 20.0 deg" in c["refused"] for c in refused)
    assert r["best"]["gains"]["attitude_hz"] <= 2.0 and v["candidates"][0]["refused"] is None
    kept = [c for c in v["candidates"] if not c["refused"]]
    assert r["best"]["verified_cost"] == min(c["verified_cost"] for c in kept)
    assert min(c["verified_cost"] for c in refused) < r["best"]["verified_cost"]  # (refused despite a lower cost)


def test_a_verification_that_fails_keeps_the_finished_search_unverified_and_says_so():
    class LostWorker(_Landscape):
        def map(self, fn, jobs):
            if any(seconds > self.edge_s for *_, seconds, _w in jobs):
                raise RuntimeError("a worker process died")
            return super().map(fn, jobs)

    cases = [tune.Case("tilt", 0)]
    r = tune.tune(cases, kind="cascaded", start={"attitude_hz": 1.5}, seconds=0.5, seed=3, generations=2,
                  population=4, verify_seconds=2.0, backend=LostWorker())
    assert r["best"] == r["search_best"] and "a worker process died" in r["verification"]["error"]
