"""Learn on the hover task with Stable-Baselines3: a short PPO run of a residual policy around the trim command.

The environment is the Gymnasium API of flapsim's dm_control hover task (flapsim.hover.gym_env): the Purdue
hummingbird robot, its voltage command as the action, its IMU and motion capture as observations, one action
every 14.7 ms (about half a wingbeat).  Hover is unstable without feedback, so the policy learns a correction
on top of the trim command rather than the whole command:

    action = trim + scale * a,   a in [-1, 1]^4   (ResidualTrim below; scale in V, V, V and cycles)

The run prints the mean return and episode length of the deterministic policy before and after training, with
the trim command alone and with random residuals as references, on five episodes the training never sees (an
episode of 2 s holds up to 137 actions: it ends once its clock reaches the limit).  With
the defaults (20480 steps, about 7 minutes of wall time on one CPU core) the trained policy earns more than the
trim command alone and stays up about as long (mean return 26.5 against 22.0, 91 against 90 actions of 137, seed
0); it does not yet hover: that takes far more samples, where flapsim's LQR (flapsim hover) needs none.

    python examples/learn_hover_sb3.py [--timesteps N] [--seconds S] [--episodes E] [--seed K]

Needs the rl extra (Stable-Baselines3 and PyTorch): pip install "flapsim[rl]".
"""

import argparse
import math
import time

import gymnasium as gym
import numpy as np

import flapsim.hover.gym_env as ge
from flapsim.hover.env import TaskOptions

DT = TaskOptions().control_timestep  # s between actions

#: The residual's full scale per action component: amplitude V, differential V, bias V, split cycle (cycles).
SCALE = np.array([1.0, 0.5, 0.5, 0.02])


class ResidualTrim(gym.ActionWrapper):
    """Actions in [-1, 1]^4, applied as the task's current trim command plus ``SCALE`` times them, clipped to the
    robot's action bounds (the task's trim is the orbit's command of the episode's robot)."""

    def __init__(self, env):
        super().__init__(env)
        self._lo, self._hi = env.action_space.low, env.action_space.high
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=env.action_space.shape, dtype=np.float32)

    def action(self, a):
        trim = np.asarray(self.env.unwrapped.task.trim_action, dtype=float)
        return np.clip(trim + SCALE * np.clip(a, -1.0, 1.0), self._lo, self._hi)


def make_env(seconds: float):
    return gym.wrappers.FlattenObservation(ResidualTrim(gym.make(ge.ENV_ID, time_limit=seconds)))


def evaluate(env, act, episodes: int, seed: int) -> tuple[float, float]:
    """Mean return and mean episode length (actions) of ``act(obs)`` over ``episodes`` seeded episodes."""
    returns, lengths = [], []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed + ep)
        total, n = 0.0, 0
        while True:
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            n += 1
            if terminated or truncated:
                break
        returns.append(total)
        lengths.append(n)
    return float(np.mean(returns)), float(np.mean(lengths))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=20480,
                   help="PPO training steps (actions; 20480, the default, are 301 s of flight)")
    p.add_argument("--seconds", type=float, default=2.0, help="episode length, s (default 2)")
    p.add_argument("--episodes", type=int, default=5, help="evaluation episodes per policy (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of training and evaluation (default 0)")
    args = p.parse_args(argv)
    if args.timesteps < 64 or args.seconds <= 0 or args.episodes < 1:
        p.error("--timesteps must be >= 64, --seconds > 0 and --episodes >= 1")
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    except ImportError:
        p.error('this example needs Stable-Baselines3 and PyTorch: pip install "flapsim[rl]"')

    # the observations' running mean and spread, learnt in training (metres, rad/s and m/s^2 differ by 1e2)
    env = VecNormalize(DummyVecEnv([lambda: make_env(args.seconds)]), norm_obs=True, norm_reward=False)
    env.seed(args.seed)
    eval_env = make_env(args.seconds)
    n_steps = min(1024, args.timesteps)
    model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=min(64, n_steps), learning_rate=3e-4, gamma=0.98,
                policy_kwargs={"log_std_init": -1.5, "net_arch": [64, 64]}, seed=args.seed, verbose=0)
    eval_seed = 10_000 + args.seed  # episodes the training never sees
    zero = np.zeros(env.action_space.shape, dtype=np.float32)
    eval_env.action_space.seed(args.seed)
    rows = [("trim command", *evaluate(eval_env, lambda obs: zero, args.episodes, eval_seed)),
            ("random residuals", *evaluate(eval_env, lambda obs: eval_env.action_space.sample(), args.episodes,
                                           eval_seed))]

    def ppo(obs):
        return model.predict(env.normalize_obs(obs), deterministic=True)[0]

    rows.append(("PPO, untrained", *evaluate(eval_env, ppo, args.episodes, eval_seed)))
    t0 = time.perf_counter()
    print(f"training PPO for {args.timesteps} steps ({args.timesteps * DT:.0f} s of flight)...", flush=True)
    model.learn(total_timesteps=args.timesteps)
    wall = time.perf_counter() - t0
    rows.append((f"PPO, {args.timesteps} steps", *evaluate(eval_env, ppo, args.episodes, eval_seed)))
    print(f"trained in {wall:.0f} s of wall time")
    print(f"{'policy':<22} {'mean return':>11} {'mean length':>11}  ({args.episodes} episodes of up to "
          f"{args.seconds:g} s, {math.ceil(args.seconds / DT - 1e-9)} actions)")
    for name, ret, length in rows:
        print(f"{name:<22} {ret:11.2f} {length:11.1f}")
    env.close()
    eval_env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
