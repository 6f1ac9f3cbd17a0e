"""Roll out the hover task through its Gymnasium API: the trim policy against random actions.

The environment is the dm_control hover task of the Purdue hummingbird robot (flapsim.hover.env) through
Shimmy's dm_control converter: the robot's voltage command as the action (in volts, within Flappy's
bounds), its IMU and motion capture as observations.  The trim command alone hovers for a while and then
drifts off (hover is unstable without feedback); random actions crash sooner.  A learner would start from
here (for example with gymnasium.wrappers.RescaleAction to [-1, 1] and a stable-baselines3 algorithm).

    python examples/hover_gymnasium.py [--episodes N] [--seconds S]

Needs the gym extra: pip install "flapsim[gym]".
"""

import argparse

import gymnasium as gym
import numpy as np

import flapsim.hover.gym_env as ge


def rollout(env, policy, seed: int) -> tuple[float, int, bool]:
    """One episode: (return, steps, whether it ended by crashing or leaving the box)."""
    obs, _ = env.reset(seed=seed)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, _ = env.step(policy(obs))
        total += reward
        steps += 1
        if terminated or truncated:
            return total, steps, terminated


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=3, help="episodes per policy")
    p.add_argument("--seconds", type=float, default=2.0, help="episode length, s")
    args = p.parse_args(argv)
    env = gym.make(ge.ENV_ID, time_limit=args.seconds)
    trim = np.asarray(env.unwrapped.task.trim_action)
    rng = np.random.default_rng(0)
    policies = {"trim command": lambda obs: trim, "random actions": lambda obs: env.action_space.sample()}
    env.action_space.seed(0)
    print(f"{'policy':<16} {'episode':>7} {'return':>8} {'steps':>6}  ended by")
    for name, policy in policies.items():
        for ep in range(args.episodes):
            ret, steps, crashed = rollout(env, policy, seed=int(rng.integers(1 << 31)))
            print(f"{name:<16} {ep:7d} {ret:8.2f} {steps:6d}  {'a crash or the box' if crashed else 'the time limit'}")
    env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
