"""Servo drive of wing joints from a wingbeat pattern.

Each driven joint ``J`` has three actuators named ``J_p`` (position, the PD's
stiffness), ``J_v`` (velocity, its damping) and ``J_a`` (a motor).  Given a
target angle, rate and acceleration, :class:`JointServos` commands the
position and velocity actuators with the angle and rate, and the motor with
the feed-forward torque ``I q_ddot + k (q - q_spring)``: the joint's inertia
(the diagonal of MuJoCo's mass matrix at the reference pose, armature
included) times the commanded acceleration, plus the joint's own spring.  The
PD then only corrects the aerodynamic and coupling torques.  Joints without
those three actuators (a passive hinge) are left alone.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["JointServos"]


class JointServos:
    """The servos of ``joints`` (joint name -> target key), resolved once.

    Build it before :class:`~flapsim.coupling.Aerodynamics` adds its
    stabiliser's artificial armature, so that the feed-forward inertia is
    the physical one.

    Parameters
    ----------
    model : mujoco.MjModel
    joints : dict of str to hashable
        Joint name -> the key of its target in the ``targets`` passed to :meth:`apply`.
    keyframe : int
        Keyframe of the reference pose for the inertia (default the first).
    """

    def __init__(self, model: mujoco.MjModel, joints: dict, *, keyframe: int = 0):
        d = mujoco.MjData(model)
        if model.nkey:
            mujoco.mj_resetDataKeyframe(model, d, keyframe)
        mujoco.mj_forward(model, d)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, d, M)  # mujoco 4: (m, d, dst)
        self._servos = []  # (key, qpos adr, position id, velocity id, motor id, motor gear, inertia, stiffness, ref)
        for joint, key in joints.items():
            j = model.joint(joint)
            try:
                ids = tuple(model.actuator(f"{joint}_{s}").id for s in ("p", "v", "a"))
            except KeyError:
                continue  # not servo-driven
            adr, dof = int(j.qposadr[0]), int(j.dofadr[0])
            self._servos.append((key, adr, *ids, float(model.actuator_gear[ids[2], 0]), float(M[dof, dof]),
                                 float(model.jnt_stiffness[j.id]), float(model.qpos_spring[adr])))

    def qpos_addresses(self) -> dict:
        """Target key -> qpos address of its joint."""
        return {s[0]: s[1] for s in self._servos}

    def apply(self, data: mujoco.MjData, targets) -> None:
        """Command every servo from ``targets[key] = (angle rad, rate rad/s, acceleration rad/s^2)``."""
        ctrl = data.ctrl
        for key, _, p, v, a, gear, inertia, k, ref in self._servos:
            ang, rate, acc = targets[key]
            ctrl[p] = ang
            ctrl[v] = rate
            ctrl[a] = (inertia * acc + k * (ang - ref)) / gear
