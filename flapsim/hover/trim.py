"""Hover trim from full simulations over whole wingbeats.

The vehicle flies free over whole wingbeats (after a settling wingbeat with
the body held), under its servos and flapsim's aerodynamics; in hover the
mean net external force and moment (aerodynamics and gravity), measured as
the change of total momentum, must vanish.  :func:`solve` finds the
collective amplitude, the stroke bias and the body pitch angle that make the
mean vertical force balance the weight and the mean fore-aft force and
pitching moment vanish (Newton's method with a finite-difference Jacobian);
roll and yaw moments vanish by the left-right symmetry of the command.  It
then measures the control derivatives: how each wingbeat input moves the
mean force and moments, for the controller's allocation.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from . import batch
from .vehicle import Hummingbird
from .wingbeat import WingbeatCommand

__all__ = ["Trim", "TrimError", "mean_wrench", "solve", "INPUTS", "OUTPUTS"]

#: Inputs of the control derivatives, and the outputs (mean force N, moments N m).
INPUTS = ("amplitude", "differential", "bias", "split_cycle")
OUTPUTS = ("F_z", "M_x", "M_y", "M_z")


@dataclasses.dataclass(frozen=True)
class Trim:
    """A hover trim and the control derivatives there.

    Attributes
    ----------
    command : WingbeatCommand
    body_pitch : float
        Body pitch angle at trim, rad (rotation about the body y axis).
    residual : ndarray (6,)
        Mean force (N, world x y z) and moment (N m, about the torso's centre
        of mass) over the measured wingbeats at trim.
    derivatives : ndarray (4, 4)
        d(F_z, M_x, M_y, M_z)/d(amplitude, differential, bias, split_cycle): N and N m per unit of each input
        (per V for the robot's voltage command, per rad for the idealised variants' angles, per cycle for the
        split cycle).
    weight : float
        N.
    beats : int
        Wingbeats averaged per evaluation.
    evaluations : int
    """

    command: WingbeatCommand
    body_pitch: float
    residual: np.ndarray
    derivatives: np.ndarray
    weight: float
    beats: int
    evaluations: int

    def as_dict(self) -> dict:
        return {
            **{k: float(v) for k, v in dataclasses.asdict(self.command).items()},
            "frequency": float(self.command.frequency),
            "body_pitch_deg": math.degrees(self.body_pitch),
            "residual_force_N": [float(v) for v in self.residual[:3]],
            "residual_moment_Nm": [float(v) for v in self.residual[3:]],
            "weight_N": self.weight,
        }


def mean_wrench(vehicle: Hummingbird, command: WingbeatCommand, *, body_pitch: float = 0.0, beats: int = 2,
                settle: int = 6, free: bool = True) -> np.ndarray:
    """Mean net external force (N, world) and moment (N m, about the centre of mass) over ``beats`` wingbeats.

    The torso is held at its hover pose (rotated by ``body_pitch`` about y)
    for ``settle`` wingbeats (default 6: the secondary wake then holds all its
    10 remembered strokes, so the lift is that of the periodic wake), so that the servos and the wake are past their
    start, and released at a stroke reversal (where the wings are at rest
    relative to it, so a body at rest is consistent).  The vehicle then flies
    free, so that the torso's recoil under the wings' motion counts; the mean
    force and moment are the changes of the total linear and angular momentum
    over the whole wingbeats, divided by their duration (gravity included).

    With ``free=False`` the torso stays held and the mean is that of the
    aerodynamic forces and of gravity about the torso's centre of mass (the
    wings' own inertial forces average out over whole wingbeats): the control
    derivatives are measured so, without the body's response inside the window.
    """
    m, d = vehicle.model, vehicle.data
    vehicle.reset(command, rpy=(0.0, body_pitch, 0.0))
    hold_q = d.qpos[:7].copy()
    n = int(round(beats / command.frequency / m.opt.timestep))
    vehicle.hold(settle, command.frequency)
    if free:
        vehicle.release()  # zero total momentum, not a body at rest under flapping wings

    def momentum():
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        b = vehicle.torso
        return np.concatenate([d.subtree_linvel[b] * m.body_subtreemass[b], d.subtree_angmom[b]]), d.time

    if not free:
        g = m.opt.gravity
        bodies = [b for b in range(1, m.nbody) if b != vehicle.torso]
        masses = m.body_mass[bodies]
        total = np.zeros(6)
        for _ in range(n):
            vehicle.step()
            d.qpos[:7] = hold_q
            d.qvel[:6] = 0.0
            c = d.xipos[vehicle.torso]
            for w in vehicle.aero.wings:  # the wrench each wing got in that step (either engine writes it here)
                f, tq = d.xfrc_applied[w.body, :3], d.xfrc_applied[w.body, 3:]
                total[:3] += f
                total[3:] += tq + np.cross(d.xipos[w.body] - c, f)
            total[:3] += vehicle.mass * g
            total[3:] += np.cross(d.xipos[bodies] - c, masses[:, None] * g).sum(axis=0)
        return total / n
    p0, t0 = momentum()
    vehicle.fly(n)
    p1, t1 = momentum()
    return (p1 - p0) / (t1 - t0)


class TrimError(RuntimeError):
    """The vehicle cannot be trimmed within the wingbeat limits."""


def _with(cmd, **changes):
    """``cmd`` (a WingbeatCommand or VoltageCommand) with ``changes``, saturated at its limits."""
    return type(cmd).saturated(**{**dataclasses.asdict(cmd), **changes})


def _steps(cmd) -> dict:
    """Finite-difference steps of each input of ``cmd``'s type, in its units."""
    return type(cmd).TRIM_STEPS


def _newton(vehicle: Hummingbird, cmd: WingbeatCommand, pitch: float, *, beats: int, settle: int, tol_force: float,
            max_iter: int, progress, asymmetric: bool = False) -> tuple:
    """Newton's method on (amplitude, bias, body pitch) for zero mean F_z - weight, F_x and M_y; with
    ``asymmetric`` (a vehicle whose two sides differ: a randomised robot) also on the differential for zero
    M_x.  (A symmetric vehicle's roll moment is zero at zero differential by its symmetry.)  The yaw moment is
    left to the controller: the split cycle's yaw authority is small (on randomised robots the yaw moment
    of their asymmetry can lie beyond what the split cycle's limits give), and it is reported in the
    residual.

    Returns ``(command, body pitch, wrench, evaluations)``; raises :class:`TrimError` if it does not converge.
    """
    weight = vehicle.weight
    evals = 0
    names = ("amplitude", "bias") + (("differential",) if asymmetric else ())
    rows = [2, 0, 4] + ([3] if asymmetric else [])  # net F_z, F_x, M_y (, M_x)
    scale_r = np.array([weight, weight, weight * 0.01] + [weight * 0.01] * (len(rows) - 3))

    def residual(c, p, v=vehicle):
        nonlocal evals
        evals += 1
        w = mean_wrench(v, c, body_pitch=p, beats=beats, settle=settle)
        if progress:
            unit = "rad" if isinstance(c, WingbeatCommand) else "V"
            extra = f", differential {c.differential:+.4f} {unit} -> M_x {w[3]:+.3e} N m" if asymmetric else ""
            progress(f"trim: amplitude {c.amplitude:.4f} {unit}, bias {c.bias:+.4f} {unit}, body pitch "
                     f"{math.degrees(p):+.2f} deg -> F_z {w[2]:+.5f} N, F_x {w[0]:+.5f} N, M_y {w[4]:+.3e} N m"
                     + extra)
        return w, np.array([w[k] for k in rows]) / scale_r  # (the mean wrench includes gravity)

    def command_at(x):
        return _with(cmd, **{n: float(x[i]) for i, n in enumerate(names)})

    x = np.array([getattr(cmd, n) for n in names] + [pitch])
    ip = len(names)  # the body pitch's index in x
    st = _steps(cmd)
    steps = np.array([st[n] for n in names] + [0.02])
    lim = type(cmd).TRIM_MAX_STEP
    max_step = np.array([lim if n in ("amplitude", "bias") else lim / 4 for n in names] + [0.2])
    wrench, r = residual(cmd, pitch)
    for _ in range(max_iter):
        if np.all(np.abs(r) < tol_force):
            break
        m = len(x)
        J = np.empty((m, m))
        jobs = []
        for k in range(m):
            xk = x.copy()
            xk[k] += steps[k]
            jobs.append((command_at(xk), xk[ip]))
        # the evaluations are independent: flown at once (flapsim.hover.batch; the same numbers)
        for k, (_, rk) in enumerate(batch.run(vehicle, lambda v, job: residual(job[0], job[1], v), jobs)):
            J[:, k] = (rk - r) / steps[k]
        dx = np.linalg.solve(J, -r)
        scale = min(1.0, float(np.min(max_step / np.maximum(np.abs(dx), 1e-12))))  # no step beyond max_step
        # backtracking: accept the step only if the residual shrinks (the response is far from linear when
        # the step is large, as for the passive hinge), else halve it, at most four times
        for _ in range(5):
            x_try = x + scale * dx
            c_try = command_at(x_try)
            x_try[:ip] = [getattr(c_try, n) for n in names]
            w_try, r_try = residual(c_try, float(x_try[ip]))
            if np.linalg.norm(r_try) < np.linalg.norm(r):
                break
            scale *= 0.5
        x, cmd, wrench, r = x_try, c_try, w_try, r_try
    if not np.all(np.abs(r) < 10 * tol_force):
        raise TrimError(
            f"no hover trim within the wingbeat limits after {max_iter} Newton steps: amplitude "
            f"{cmd.amplitude:.3f}, bias {cmd.bias:+.3f}, differential {cmd.differential:+.3f}, split "
            f"{cmd.split_cycle:+.3f}, body pitch {math.degrees(x[ip]):+.1f} deg leave F_z {wrench[2]:+.4f} N, "
            f"F_x {wrench[0]:+.4f} N, M_x {wrench[3]:+.2e}, M_y {wrench[4]:+.2e}, M_z {wrench[5]:+.2e} N m "
            f"(weight {weight:.4f} N)")
    return cmd, float(x[ip]), wrench, evals


#: Relative force tolerance of the trim, per command type: 0.5 % of the weight for the robot, 0.2 % for the
#: servo vehicles.  The robot's timestep is a whole number of steps per wingbeat (models/mjcf/hummingbird/
#: robot.xml), so its held-body wingbeats repeat (the per-wingbeat lift's standard deviation over wingbeats 11-68
#: 1.1e-5 of the lift; at 1e-4 s, 294.12 steps a wingbeat, it wandered by 0.35 %); but the trim's evaluations fly two wingbeats free
#: after the release, on the pitch stops met at MuJoCo's steps, and with 0.1 % its Newton steps stalled
#: with F_x at 1.5 % of the weight on the nominal robot.
TRIM_TOLERANCE = {"VoltageCommand": 5e-3, "WingbeatCommand": 2e-3}


def trim_tolerance(vehicle) -> float:
    """The relative force tolerance of ``vehicle``'s trim (see :data:`TRIM_TOLERANCE`)."""
    return TRIM_TOLERANCE.get(vehicle.command_type.__name__, 2e-3)


def solve(vehicle: Hummingbird, *, start: WingbeatCommand | None = None, beats: int = 2, settle: int = 6,
          tol_force: float | None = None, max_iter: int = 8, progress=None) -> Trim:
    """Trim ``vehicle`` for hover (see the module docstring).

    ``settle`` wingbeats with the body held precede every evaluation (6: the
    secondary wake holds all its remembered strokes, so the trim is that of
    the periodic wake; its lift is 15 % lower on the actuated vehicle and 2.3
    times lower on the passive one than after one wingbeat).  With ``settle``
    > 1 the trim is continued from the one-wingbeat trim, which Newton's method
    reaches from far more starts.  ``tol_force`` is the relative tolerance on
    the force residuals (of the weight); the moment tolerance is that times
    the weight times 1 cm.
    """
    if tol_force is None:
        tol_force = trim_tolerance(vehicle)
    if start is None:
        start = WingbeatCommand(amplitude=1.0) if vehicle.command_type is WingbeatCommand else \
            vehicle.command_type(amplitude=9.0)
    cmd, pitch, evals = start, 0.0, 0
    for s in ((1, settle) if settle > 1 else (settle,)):  # continuation in the wake's development
        cmd, pitch, wrench, n = _newton(vehicle, cmd, pitch, beats=beats, settle=s, tol_force=tol_force,
                                        max_iter=max_iter, progress=progress,
                                        asymmetric=getattr(vehicle, "drawn", None) is not None)
        evals += n
    # control derivatives at trim, body held (without its response inside the window): one-sided differences
    cmds = [cmd] + [_with(cmd, **{name: getattr(cmd, name) + _steps(cmd)[name]}) for name in INPUTS]
    held, *moved = batch.run(vehicle, lambda v, c: mean_wrench(v, c, body_pitch=pitch, beats=beats, settle=settle,
                                                               free=False), cmds)
    evals += len(cmds)
    D = np.empty((4, 4))
    for k, (name, wk) in enumerate(zip(INPUTS, moved)):
        D[:, k] = (wk[[2, 3, 4, 5]] - held[[2, 3, 4, 5]]) / _steps(cmd)[name]
    return Trim(cmd, pitch, wrench, D, vehicle.weight, beats, evals)
