"""The dm_control hover task: specs, determinism, a random rollout without warnings, the trim keeps it aloft."""

import math

import numpy as np
import pytest

fenv = pytest.importorskip("flapsim.hover.env")

FIXED = fenv.TaskOptions(start_position_m=0.0, start_angle_deg=0.0, start_velocity=0.0)


def test_reset_and_step_follow_the_specs():
    env = fenv.hover_env(seed=1, time_limit=0.2)
    spec = env.action_spec()
    lo, hi = np.array(spec.minimum), np.array(spec.maximum)
    from flapsim.hover.drive import VOLTAGE_LIMITS as LIMITS  # the robot's: its voltage command

    assert spec.shape == (4,) and spec.name.split("\t") == list(LIMITS)
    np.testing.assert_array_equal(lo, [LIMITS[n][0] for n in LIMITS])
    np.testing.assert_array_equal(hi, [LIMITS[n][1] for n in LIMITS])
    obs_spec = env.observation_spec()
    assert set(obs_spec) == {"gyro", "accelerometer", "position", "orientation", "setpoint", "previous_action"}
    ts = env.reset()
    assert ts.first()
    for name, s in obs_spec.items():
        s.validate(ts.observation[name])
    np.testing.assert_allclose(np.linalg.norm(ts.observation["orientation"]), 1.0, atol=1e-9)
    spec.validate(env.task.trim_action)
    ts = env.step(env.task.trim_action)
    assert ts.mid() and isinstance(ts.reward, float) and ts.discount == 1.0
    assert -0.1 < ts.reward <= 1.0
    np.testing.assert_allclose(ts.observation["previous_action"], env.task.trim_action)
    # the episode ends at the time limit: 0.2 s = 14 control steps of 14.7 ms
    steps = 1
    while not ts.last():
        ts = env.step(env.task.trim_action)
        steps += 1
    assert steps == math.ceil(0.2 / env.control_timestep() - 1e-9)
    with pytest.raises(ValueError, match="action must be 4 finite numbers"):
        env.reset()
        env.step(np.zeros(5))


def _rollout(seed, n, actions_seed=7):
    env = fenv.hover_env(seed=seed, options=fenv.TaskOptions(max_wind=0.5), time_limit=5.0)
    spec = env.action_spec()
    rng = np.random.default_rng(actions_seed)
    ts = env.reset()
    out = [np.concatenate([ts.observation[k] for k in sorted(ts.observation)])]
    rewards = []
    for _ in range(n):
        a = env.task.trim_action + rng.normal(0.0, 0.05, spec.shape[0]) * (spec.maximum - spec.minimum)
        ts = env.step(np.clip(a, spec.minimum, spec.maximum))
        out.append(np.concatenate([ts.observation[k] for k in sorted(ts.observation)]))
        rewards.append(ts.reward)
        if ts.last():
            break
    return env, np.array(out), np.array(rewards)


def test_the_same_seed_gives_the_same_episode_and_another_seed_another():
    _, a, ra = _rollout(3, 12)
    _, b, rb = _rollout(3, 12)
    _, c, _ = _rollout(4, 12)
    np.testing.assert_array_equal(a, b)  # bit for bit
    np.testing.assert_array_equal(ra, rb)
    assert not np.array_equal(a[0], c[0])  # the start (and the wind) are drawn from the seed


def test_a_random_action_rollout_runs_without_mujoco_warnings_and_recompiles_safely():
    env, obs, _ = _rollout(5, 25, actions_seed=11)
    assert np.all(np.isfinite(obs))
    assert not any(w.number for w in env.physics.data.ptr.warning)
    first_model = env.physics.model.ptr._address
    ts = env.reset()  # composer recompiles: servos and aerodynamics rebind
    ts = env.step(env.task.trim_action)
    assert np.all(np.isfinite(ts.observation["position"]))
    assert env.task._hook.aero.steps > 0
    assert env.physics.model.opt.density == 0.0  # MuJoCo's own fluid model stays off
    assert isinstance(first_model, int)


@pytest.mark.parametrize("variant", ["robot", "actuated"])
def test_the_trimmed_wingbeat_held_constant_keeps_the_vehicle_aloft_for_the_first_wingbeats(variant):
    """Open loop at the trim: the altitude holds for six wingbeats.  The robot's pitch mode doubles in 9
    wingbeats (README, modes), so by then it has tilted and its reward is low; the idealised vehicle's
    doubles in 39 and it is still level (reward > 0.5)."""
    env = fenv.hover_env(seed=0, variant=variant, options=FIXED)
    ts = env.reset()
    z0 = float(ts.observation["position"][2])
    beats = 0.0
    while beats < 6:  # six wingbeats, open loop (hover is unstable, so not much longer)
        ts = env.step(env.task.trim_action)
        beats = env.physics.data.time * env.task.trim.command.frequency
        assert not ts.last()
    t = env.physics.data.time
    free_fall = 0.5 * 9.81 * t * t  # 15 cm: what it would have dropped without the aerodynamics' thrust
    assert abs(float(ts.observation["position"][2]) - z0) < 0.1 * free_fall
    if variant == "actuated":
        assert ts.reward > 0.5


def test_bad_task_options_are_rejected_by_name():
    with pytest.raises(ValueError, match="TaskOptions.box_m"):
        fenv.TaskOptions(box_m=0.0)
    with pytest.raises(ValueError, match="TaskOptions.setpoint"):
        fenv.TaskOptions(setpoint=(0.0, 0.3))
    with pytest.raises(ValueError, match="TaskOptions.max_wind"):
        fenv.TaskOptions(max_wind=float("nan"))


def test_an_idealised_variant_keeps_its_wingbeat_action():
    from flapsim.hover.wingbeat import LIMITS

    env = fenv.hover_env(seed=0, variant="actuated", options=FIXED, time_limit=0.1)
    spec = env.action_spec()
    assert spec.shape == (6,) and spec.name.split("\t") == list(LIMITS)
    ts = env.reset()
    ts = env.step(env.task.trim_action)
    assert np.all(np.isfinite(ts.observation["position"]))


def test_randomised_robots_fly_their_own_model_and_trim_each_episode():
    """With randomize_robots = 2 each episode's physics is the robot drawn from its seed (the same masses,
    springs, stops and motor gains as Hummingbird(randomize=seed), a separately built model), it starts at that
    robot's trim (its common split kept through the actions), and an episode of the same robot again has the same
    model (no draw compounds)."""
    import dataclasses

    from flapsim.hover.vehicle import Hummingbird

    trims = {}

    def trim_of(seed):  # a stand-in for the trim solve: a distinguishable command per robot, no seconds spent
        base = env.task.nominal_trim
        cmd = dataclasses.replace(base.command.changed(bias=0.1 * (seed + 1)), common_split=-0.02 * (seed + 1))
        trims[seed] = dataclasses.replace(base, command=cmd)
        return trims[seed]

    env = fenv.hover_env(seed=3, options=fenv.TaskOptions(randomize_robots=2, start_on_orbit=False, **{
        k: 0.0 for k in ("start_position_m", "start_angle_deg", "start_velocity")}), time_limit=0.05)
    env.task._trim_of = trim_of
    seen = {}
    for _ in range(8):
        env.reset()
        k, m = env.task.robot, env.physics.model.ptr
        assert k in (0, 1)
        ref = Hummingbird("robot", randomize=k, engine="python").model
        for name in ("jnt_stiffness", "qpos_spring", "jnt_range", "actuator_gainprm", "actuator_biasprm",
                     "body_mass", "body_inertia"):
            np.testing.assert_allclose(getattr(m, name), getattr(ref, name), rtol=1e-12, err_msg=name)
        np.testing.assert_array_equal(env.task.trim_action, trims[k].command.as_tuple())
        # the action is the four inputs; the trim's common split (a setting, not an action) stays the robot's
        assert len(env.task.trim_action) == 4
        env.step(env.task.trim_action + np.array([0.5, 0.0, 0.0, 0.01]))
        assert env.task.pattern._cmd.common_split == trims[k].command.common_split != 0.0
        assert env.task.pattern._cmd.amplitude == pytest.approx(trims[k].command.amplitude + 0.5)
        seen.setdefault(k, m.body_mass.copy())
        np.testing.assert_array_equal(m.body_mass, seen[k])
    assert set(seen) == {0, 1}
    with pytest.raises(ValueError, match="no build-to-build spread"):
        fenv.HoverTask(env.task.nominal_trim, variant="actuated", options=fenv.TaskOptions(randomize_robots=2))


def test_the_robot_task_starts_on_its_orbit_at_t_0():
    """An episode of the robot starts on its free hover motion moved to t = 0: after one control step it is where a
    Hummingbird started on the same (shifted) orbit and flown with the same command is (within 20 um and 1e-3 in
    the attitude's quaternion), and the trim action is the orbit's command."""
    from flapsim.aero import AeroConfig
    from flapsim.hover import orbit, sim
    from flapsim.hover.vehicle import Hummingbird

    env = fenv.hover_env(seed=0, options=FIXED, time_limit=0.2)
    ts = env.reset()
    task = env.task
    assert task.orbit is not None and env.physics.data.time == 0.0
    orb = sim.orbit_for("robot", AeroConfig())
    np.testing.assert_array_equal(task.trim_action, orb.command.as_tuple())
    ts = env.step(task.trim_action)
    v = Hummingbird("robot", engine="python")
    orbit.start(v, orbit.shifted(orb, -orb.time, v.aero._arena.layout), position=task.options.setpoint)
    n = round(env.control_timestep() / v.model.opt.timestep)
    for _ in range(n):
        v.step()
    # (not to round-off: dm_control's step differs from a plain mj_step loop; from the held-body release the
    # body would be pitched by the trim's -6.1 deg, 0.05 in the quaternion)
    np.testing.assert_allclose(env.physics.data.qpos[:3], v.data.qpos[:3], atol=2e-5)
    np.testing.assert_allclose(env.physics.data.qpos[3:7], v.data.qpos[3:7], atol=1e-3)
    with pytest.raises(ValueError, match="start_on_orbit"):
        fenv.TaskOptions(start_on_orbit=1)
    with pytest.raises(ValueError, match="level_trim"):
        fenv.TaskOptions(level_trim="no")


def test_the_robot_task_starts_on_the_orbit_its_level_trim_option_names(monkeypatch):
    """TaskOptions.level_trim goes to the orbit the episode starts on (sim.orbit_for's ``level``)."""
    from flapsim.hover import sim

    asked = []
    real = sim.orbit_for
    monkeypatch.setattr(sim, "orbit_for", lambda *a, **k: (asked.append(k.get("level")), real(*a, **k))[1])
    for level in (True, False):
        env = fenv.hover_env(seed=0, options=fenv.TaskOptions(level_trim=level, **{
            k: 0.0 for k in ("start_position_m", "start_angle_deg", "start_velocity")}), time_limit=0.05)
        asked.clear()
        env.reset()
        assert asked[0] is level, asked  # (the levelled orbit then asks for the one it starts from: False)
