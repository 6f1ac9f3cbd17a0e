"""The hover task with the Gymnasium API (flapsim.hover.gym_env): the dm_env task's spaces, seeds and steps."""

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import flapsim.hover.gym_env as ge  # noqa: E402
from flapsim.hover.drive import VOLTAGE_LIMITS  # noqa: E402
from flapsim.hover.env import TaskOptions, hover_env  # noqa: E402


def test_the_spaces_are_the_dm_env_specs():
    env = gym.make(ge.ENV_ID)
    dm = hover_env(seed=0)
    lo, hi = zip(*VOLTAGE_LIMITS.values())
    np.testing.assert_array_equal(env.action_space.low, lo)
    np.testing.assert_array_equal(env.action_space.high, hi)
    for name, spec in dm.observation_spec().items():
        assert env.observation_space[name].shape == spec.shape, name
    env.close()


def test_a_seed_gives_the_dm_env_episode_of_that_seed_step_for_step():
    """reset(seed=s) draws the start of hover_env(seed=s) (a random start and wind), and the same actions give
    the same observations and rewards; another seed starts elsewhere."""
    opts = TaskOptions(start_position_m=0.02, start_angle_deg=5.0, max_wind=0.2)
    env = ge.hover_gym_env(options=opts)
    obs, _ = env.reset(seed=3)
    dm = hover_env(seed=3, options=opts)
    ts = dm.reset()
    for k in ts.observation:
        np.testing.assert_array_equal(obs[k], ts.observation[k])
    a = env.unwrapped.task.trim_action
    for _ in range(4):
        obs, r, terminated, truncated, _ = env.step(a)
        ts = dm.step(a)
        assert r == ts.reward and not terminated and not truncated
        np.testing.assert_array_equal(obs["position"], ts.observation["position"])
    other, _ = env.reset(seed=4)
    assert not np.array_equal(other["position"], ts.observation["position"])
    env.close()


def test_the_time_limit_truncates_and_a_frame_renders_headless():
    env = ge.hover_gym_env(seed=0, time_limit=0.05, render_mode="rgb_array", render_kwargs={"width": 64, "height": 48})
    env.reset(seed=0)
    steps = 0
    truncated = terminated = False
    while not (truncated or terminated):
        _, _, terminated, truncated, _ = env.step(env.unwrapped.task.trim_action)
        steps += 1
    assert truncated and not terminated and steps == 4  # 0.05 s in 14.7 ms control steps
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.std() > 0  # something drawn, not a blank image
    env.close()


def test_the_environment_passes_gymnasiums_checker():
    """Gymnasium's own checker (spaces, reset/step signatures, seeding determinism) raises nothing; its only
    remarks are its recommendations to normalise the action space, which stays in volts as the dm_env spec
    (gymnasium.wrappers.RescaleAction gives [-1, 1] to a learner that wants it), and to bound the
    observations, which are unbounded by nature (rates, accelerations, positions)."""
    from gymnasium.utils.env_checker import check_env

    env = ge.hover_gym_env(seed=0, time_limit=0.1)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    remarks = ("symmetric and normalized space", "observation space maximum value is infinity",
               "observation space minimum value is -infinity")
    others = [str(w.message) for w in caught if not any(r in str(w.message) for r in remarks)]
    assert others == []
    env.close()
