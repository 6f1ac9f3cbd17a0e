"""The hover task with the Gymnasium API: the same task, seeds and specs as :func:`flapsim.hover.env.hover_env`.

The dm_control task is wrapped by Shimmy's ``DmControlCompatibilityV0`` (the Farama Foundation's
maintained converter from dm_control to Gymnasium), not by a wrapper of flapsim's own::

    import gymnasium as gym
    import flapsim.hover.gym_env  # registers "flapsim/Hover-v0"

    env = gym.make("flapsim/Hover-v0")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.unwrapped.task.trim_action)

* **Observation space**: a ``Dict`` of the dm_env observations (``gyro`` rad/s, ``accelerometer`` m/s^2,
  ``position`` m, ``orientation`` w x y z, ``setpoint`` m, ``previous_action`` in the action's units).
* **Action space**: a ``Box`` with the dm_env action spec's bounds (the robot's voltage command: amplitude,
  differential, bias in V, split cycle; an idealised variant's wingbeat command).
* **Seeds**: ``reset(seed=s)`` seeds the task's random state as ``hover_env(seed=s)`` does, so both APIs
  draw the same start and wind (tested).  ``terminated``: the task's termination (a crash, tilt past 90
  deg, leaving the box); ``truncated``: the episode's time limit.

Needs the ``gym`` extra: ``pip install "flapsim[gym]"`` (gymnasium, shimmy[dm-control]).
"""

from __future__ import annotations

from .._display import default_gl

__all__ = ["ENV_ID", "hover_gym_env"]

#: The Gymnasium id registered on import of this module.
ENV_ID = "flapsim/Hover-v0"


def hover_gym_env(seed: int | None = None, *, render_mode: str | None = None, render_kwargs: dict | None = None,
                  **task):
    """A Gymnasium environment of the hover task.

    ``seed`` (default 0) seeds the first episodes as :func:`flapsim.hover.env.hover_env` does (``reset(seed=)``
    reseeds); ``render_mode``: None, ``"rgb_array"`` (frames from the model's tracking camera through MuJoCo's
    offscreen renderer; headless it needs ``MUJOCO_GL=egl``) or Shimmy's other modes; ``render_kwargs``:
    e.g. ``{"width": 480, "height": 360, "camera_id": "track"}``; ``task``: the keywords of ``hover_env``
    (``variant``, ``options``, ``config``, ``time_limit`` s).
    """
    try:
        from shimmy import DmControlCompatibilityV0
    except ImportError as exc:  # named, with what to install
        raise ImportError('the Gymnasium environment needs shimmy and gymnasium: pip install "flapsim[gym]"') from exc
    from .env import hover_env

    kwargs = dict(render_kwargs or {})
    if render_mode in ("rgb_array", "depth_array"):
        kwargs.setdefault("camera_id", "track")
    return DmControlCompatibilityV0(hover_env(0 if seed is None else int(seed), **task), render_mode=render_mode,
                                    render_kwargs=kwargs)


def _register() -> None:
    default_gl()  # (headless: Shimmy's renderer import would otherwise try GLFW)
    try:
        import gymnasium
    except ImportError as exc:
        raise ImportError('flapsim.hover.gym_env needs gymnasium and shimmy: pip install "flapsim[gym]"') from exc
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point="flapsim.hover.gym_env:hover_gym_env", disable_env_checker=False)


_register()
