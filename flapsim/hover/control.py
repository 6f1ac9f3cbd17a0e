"""Hover controllers: the interface, sensors with noise and delay, and a cascaded controller.

A controller is any object with

* ``rate_hz`` -- how often it runs (Hz);
* ``reset(trim, setpoint)`` -- called once before the run, with the
  :class:`~flapsim.hover.trim.Trim` and the :class:`Setpoint`;
* ``update(reading, setpoint) -> WingbeatCommand`` -- called at ``rate_hz``
  with a :class:`Reading` (what the sensors report, averaged since the last
  call), returning the wingbeat command to apply from the next stroke reversal.

:class:`CascadedHover` is position -> attitude -> wingbeat inputs: second-order
position and altitude loops give a desired acceleration; it becomes a desired
tilt and thrust; a geometric attitude loop gives desired moments; control
derivatives (those it is given, else the trim's) allocate thrust and moments to
amplitude, differential, bias and split cycle.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import mujoco
import numpy as np

from .drive import CONTROL_RATE_HZ
from .trim import Trim
from .vehicle import Measurement
from .wingbeat import WingbeatCommand

__all__ = ["Setpoint", "Reading", "Sensors", "HoverGains", "CascadedHover", "OpenLoop", "FreezeAfter"]

G = 9.81


@dataclasses.dataclass(frozen=True)
class Setpoint:
    """Where to hover: ``position`` (m, world) and ``yaw`` (rad)."""

    position: tuple = (0.0, 0.0, 0.3)
    yaw: float = 0.0


@dataclasses.dataclass(frozen=True)
class Reading:
    """What the controller gets: pose (m, rotation matrix), velocity estimate (m/s), body rates (rad/s)."""

    t: float
    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    gyro: np.ndarray


class Sensors:
    """Filters the measurements over a sliding window, adds noise and delay.

    Every reading is the mean over the last ``window`` seconds (default one
    wingbeat at 34 Hz): a moving average notches out the body's rocking at the
    wingbeat frequency and its harmonics, as a flight controller's filter must.

    Parameters
    ----------
    position_noise : float
        Standard deviation of the position measurement, m.
    attitude_noise : float
        Standard deviation of the orientation measurement (a small rotation), rad.
    gyro_noise : float
        Standard deviation of each gyro axis, rad/s.
    delay : float
        Age of the reading the controller gets, s.
    window : float
        Averaging window, s.
    seed : int
        Random seed (the same seed gives the same run, bit for bit).
    mocap_rate_hz, imu_rate_hz : float or None
        Sample rates of the motion capture (position, orientation) and of the gyro, Hz; between samples the
        last one is held.  None: every simulation step, with the noise added to the reading instead.
    mocap_delay : float
        Age of the motion-capture samples when they arrive, s.
    gyro_bias : array (3,)
        Constant gyro bias, rad/s, added to every sample.

    :meth:`robot` gives the Purdue robot's sensors, :meth:`ideal` none of the imperfections.
    """

    def __init__(self, *, position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0, delay=0.0, window=1 / 34.0, seed=0,
                 mocap_rate_hz=None, imu_rate_hz=None, mocap_delay=0.0, gyro_bias=(0.0, 0.0, 0.0)):
        for name, v in (("position_noise", position_noise), ("attitude_noise", attitude_noise),
                        ("gyro_noise", gyro_noise), ("delay", delay), ("window", window),
                        ("mocap_delay", mocap_delay)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"sensors {name} must be >= 0, got {v!r}")
        for name, v in (("mocap_rate_hz", mocap_rate_hz), ("imu_rate_hz", imu_rate_hz)):
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"sensors {name} must be a positive rate (Hz) or None, got {v!r}")
        self.position_noise, self.attitude_noise, self.gyro_noise, self.delay = (
            position_noise, attitude_noise, gyro_noise, delay)
        self.window = window
        self.mocap_rate_hz, self.imu_rate_hz, self.mocap_delay = mocap_rate_hz, imu_rate_hz, float(mocap_delay)
        self.gyro_bias = gyro_bias
        self.rng = np.random.default_rng(seed)
        self._win = collections.deque()
        self._sum = [0.0] * 10  # position 3, quaternion 4, gyro 3 (each sample times its steps)
        self._count = 0  # steps in the window
        self._filled = False
        self._queue = collections.deque()
        self._last_pos = None
        self._mocap_line = collections.deque()  # (time, position, quaternion) samples in flight (the delay)
        self._mocap = None  # the latest arrived mocap sample (position, quaternion)
        self._next_mocap = 0.0
        self._gyro = None
        self._next_imu = 0.0
        self._q_est = None  # the attitude estimator's quaternion (gyro-propagated, mocap-corrected)
        self._q_hist = collections.deque()  # (time, estimate) over the mocap delay
        self._t_prev = None

    @property
    def gyro_bias(self) -> np.ndarray:
        """The constant gyro bias, rad/s (3,): a read-only copy; assign a new one to change it."""
        return self._gyro_bias

    @gyro_bias.setter
    def gyro_bias(self, value) -> None:
        bias = np.array(value, dtype=float)
        if bias.shape != (3,) or not np.all(np.isfinite(bias)):
            raise ValueError(f"sensors gyro_bias must be three finite rates, rad/s, got {value!r}")
        bias.setflags(write=False)
        self._gyro_bias, self._bias = bias, tuple(bias.tolist())  # (the floats the IMU samples add)

    #: The Purdue robot's sensors as Flappy simulates them (purdue-biorobotics/flappy,
    #: flappy/envs/fwmav/sensor.py, sim_config.json): motion capture at 200 Hz, 30 ms late, noise 1e-4 m and
    #: 0.005 rad; IMU at 1 kHz, gyro noise 3 deg/s and a bias drawn per run from N(0, (0.02, 0.03, 0.015) rad/s).
    ROBOT = {"mocap_rate_hz": 200.0, "mocap_delay": 0.030, "position_noise": 1e-4, "attitude_noise": 0.005,
             "imu_rate_hz": 1000.0, "gyro_noise": math.radians(3.0)}
    ROBOT_GYRO_BIAS_SD = (0.02, 0.03, 0.015)

    @classmethod
    def robot(cls, seed: int = 0, **overrides) -> "Sensors":
        """The robot's sensors (see :data:`ROBOT`), the gyro bias drawn from ``seed``."""
        bias = np.random.default_rng([int(seed), 1]).normal(0.0, cls.ROBOT_GYRO_BIAS_SD)
        return cls(**{**cls.ROBOT, "gyro_bias": bias, "seed": seed, **overrides})

    @classmethod
    def ideal(cls, seed: int = 0, **overrides) -> "Sensors":
        """Noise-free, undelayed sensors sampled every step (the window's average only)."""
        return cls(seed=seed, **overrides)

    def sample(self, m: Measurement, steps: int = 1) -> None:
        """Take one measurement, standing for the next ``steps`` simulation steps (1: every step).

        A native run flies whole stretches between the sensors' own sample times (:meth:`next_due`), in which the
        held samples do not change: the one measurement then counts ``steps`` times in the window's mean."""
        self.take(m.t, m.position.tolist(), m.quaternion.tolist(), m.gyro.tolist(), int(steps))

    def take(self, t: float, pos, quat, gyro, w: int = 1) -> None:
        """:meth:`sample` on plain floats: time (s), position (3, m), quaternion (4), gyro (3, rad/s) as
        sequences, standing for ``w`` steps (as :meth:`flapsim.hover.vehicle.Hummingbird.readout` gives them).
        A native 6 s flight takes some eight thousand samples; on ten floats, Python's arithmetic costs a fraction
        of numpy's per-call overhead (the same operations in the same order: the same bits as on arrays)."""
        if self.mocap_rate_hz is not None or self.imu_rate_hz is not None:
            pos, quat, gyro = self._sampled_values(t, pos, quat, gyro)
        win = self._win
        if win:
            prev = win[-1][1]
            if quat[0] * prev[3] + quat[1] * prev[4] + quat[2] * prev[5] + quat[3] * prev[6] < 0.0:
                # keep the quaternions of the window in one hemisphere, so that their mean is meaningful
                quat = (-quat[0], -quat[1], -quat[2], -quat[3])
        v = (*pos, *quat, *gyro)
        if win and t - win[0][0] >= self.window * (1 - 1e-6) - 2e-4:
            self._filled = True  # the window has spanned its whole width once
        win.append((t, v, w))
        acc = self._sum
        for j in range(10):
            acc[j] += v[j] * w
        self._count += w
        while win and win[0][0] < t - self.window + 1e-12:
            _, v0, w0 = win.popleft()
            for j in range(10):
                acc[j] -= v0[j] * w0
            self._count -= w0

    def next_due(self, now: float | None = None) -> float | None:
        """The next time (s) at which a sample is taken or a late one arrives; None if the sensors sample every
        step (the ideal ones, and any with an unsampled channel).

        ``now``: the time of a :meth:`sample` about to be taken: the next time after it (what this returns once
        that sample is in), so that a runner can fly the whole stretch up to it at once."""
        if self.mocap_rate_hz is None or self.imu_rate_hz is None:
            return None
        # (each time less its channel's tolerance: the earliest step start at which _sampled takes it)
        tm, ti = _tol(self.mocap_rate_hz), _tol(self.imu_rate_hz)
        if now is None:
            due = min(self._next_mocap - tm, self._next_imu - ti)
            if self._mocap_line:
                due = min(due, self._mocap_line[0][0] + self.mocap_delay - tm)
            return due
        mocap_now, nm = _schedule(self._next_mocap, self.mocap_rate_hz, now)  # (the rule _sampled follows)
        ni = _schedule(self._next_imu, self.imu_rate_hz, now, force=self._gyro is None)[1]
        due = min(nm - tm, ni - ti)
        for ts, _, _ in self._mocap_line:  # the first sample still in flight after this one's arrivals
            if ts > now - self.mocap_delay + tm:
                return min(due, ts + self.mocap_delay - tm)
        # (a delay within the tolerance: the sample arrives in the same call, nothing more to wait for)
        return min(due, now + self.mocap_delay - tm) if mocap_now and self.mocap_delay > tm else due

    #: Gain of the attitude estimator's correction towards each (late) motion-capture sample: with 200 Hz
    #: samples a time constant of about 0.1 s.
    ESTIMATOR_GAIN = 0.05

    def _sampled(self, m: Measurement) -> Measurement:
        """What the sensors report at time m.t: held samples at their rates, noise and bias at sampling; with a
        late motion capture, the attitude of an estimator that runs at the IMU's samples (as the robot's does:
        Flappy's sensor fusion): it integrates the gyro sample it holds over the time it held it and corrects
        towards each motion-capture sample as it arrives.  Between samples nothing changes, so a runner that
        samples once per stretch between the due times (:meth:`next_due`) reads what a per-step one does."""
        pos, quat, gyro = self._sampled_values(m.t, m.position.tolist(), m.quaternion.tolist(), m.gyro.tolist())
        return Measurement(m.t, np.array(pos, dtype=float), np.array(quat, dtype=float), np.array(gyro, dtype=float),
                           m.accelerometer)

    def _sampled_values(self, t: float, pos, quat, gyro):
        """:meth:`_sampled` on plain floats: (position, quaternion, gyro) as tuples."""
        rng = self.rng
        quat_true = quat
        estimating = self.mocap_delay > 0 and self.mocap_rate_hz is not None
        arrived = []
        if self.mocap_rate_hz is not None:
            taken, after = _schedule(self._next_mocap, self.mocap_rate_hz, t)
            if taken:
                p = tuple(pos)
                if self.position_noise:
                    nx, ny, nz = rng.normal(0.0, self.position_noise, 3).tolist()
                    p = (p[0] + nx, p[1] + ny, p[2] + nz)
                qn = tuple(quat)
                if self.attitude_noise:
                    axis, angle = _axis_angle(*rng.normal(0.0, self.attitude_noise, 3).tolist())
                    qn = _quat_mul(qn, _axis_angle_quat(axis, angle))
                self._mocap_line.append((t, p, qn))
                self._next_mocap = after
            while self._mocap_line and self._mocap_line[0][0] <= t - self.mocap_delay + _tol(self.mocap_rate_hz):
                ts, p, qn = self._mocap_line.popleft()
                self._mocap = (p, qn)
                arrived.append((ts, qn))
            if self._mocap is not None:
                pos, quat = self._mocap
        if self.imu_rate_hz is not None:
            taken, after = _schedule(self._next_imu, self.imu_rate_hz, t, force=self._gyro is None)
            if taken:
                if estimating:
                    self._propagate(t, quat_true)  # with the sample held until now
                b = self._bias
                g = (gyro[0] + b[0], gyro[1] + b[1], gyro[2] + b[2])
                if self.gyro_noise:
                    nx, ny, nz = rng.normal(0.0, self.gyro_noise, 3).tolist()
                    g = (g[0] + nx, g[1] + ny, g[2] + nz)
                self._gyro = g
                self._next_imu = after
            gyro = self._gyro
        if estimating:
            if self.imu_rate_hz is None:  # a gyro read every step: the estimate moves every step
                self._propagate(t, quat_true)
                self._gyro = tuple(gyro)
            for ts, qm in arrived:
                self._correct(ts, qm)
            quat = self._q_est
        return tuple(pos), tuple(quat), tuple(gyro)

    def _propagate(self, t, q_start):
        """The estimate carried to time t by the gyro sample held since the last IMU sample (started from the
        true attitude ``q_start`` at the first); kept in the history the late samples are compared with."""
        if self._q_est is None:
            self._q_est = tuple(float(x) for x in q_start)
        elif self._gyro is not None and t > self._t_prev:
            dt = t - self._t_prev
            g = self._gyro
            axis, angle = _axis_angle(g[0] * dt, g[1] * dt, g[2] * dt)
            self._q_est = _normalised(_quat_mul(self._q_est, _axis_angle_quat(axis, angle)))
        self._t_prev = t
        hist = self._q_hist
        hist.append((t, self._q_est))
        while hist and hist[0][0] < t - self.mocap_delay - 0.02:
            hist.popleft()

    def _correct(self, ts, qm):
        """Turn the estimate towards a motion-capture sample taken at time ts, by the error between the sample
        and the estimate then."""
        # the estimate nearest in time to the sample (the first of two as near): the times increase, so the
        # distance falls to its least and then rises
        best, then = math.inf, None
        for th, qh in self._q_hist:
            dist = abs(th - ts)
            if dist < best:
                best, then = dist, qh
            elif dist > best:
                break
        err = np.zeros(3)
        inv = (then[0], -then[1], -then[2], -then[3])  # (the conjugate, as mju_negQuat: exact)
        qe = np.array(_quat_mul(inv, tuple(qm)))
        mujoco.mju_quat2Vel(err, qe, 1.0)  # body-frame rotation from the estimate then to the sample
        k = self.ESTIMATOR_GAIN
        ex, ey, ez = err.tolist()
        axis, angle = _axis_angle(k * ex, k * ey, k * ez)
        self._q_est = _normalised(_quat_mul(self._q_est, _axis_angle_quat(axis, angle)))

    def read(self, t: float) -> Reading | None:
        """The reading due at time ``t`` (the window's mean, ``delay`` old), or None yet.

        Nothing is reported until the window has filled once (a partial window
        would pass the in-beat rocking straight to the controller).
        """
        if self._filled:
            mean = [x / self._count for x in self._sum]
            pos, gyro = np.array(mean[:3]), np.array(mean[7:])
            R = _quat_to_matrix(np.array(mean[3:7]))  # the normalised mean quaternion: the window's mean attitude
            rng = self.rng
            sampled = self.mocap_rate_hz is not None or self.imu_rate_hz is not None  # noise added at sampling
            if self.position_noise and not sampled:
                pos += rng.normal(0.0, self.position_noise, 3)
            if self.gyro_noise and not sampled:
                gyro += rng.normal(0.0, self.gyro_noise, 3)
            if self.attitude_noise and not sampled:
                R = R @ _rotvec_to_matrix(rng.normal(0.0, self.attitude_noise, 3))
            self._queue.append((t, pos, R, gyro))
        ready = None
        while self._queue and self._queue[0][0] <= t - self.delay + 1e-12:
            ready = self._queue.popleft()
        if ready is None:
            return None
        tm, pos, R, gyro = ready
        if self._last_pos is None:
            vel = np.zeros(3)
        else:
            dt = tm - self._last_pos[0]
            vel = (pos - self._last_pos[1]) / dt if dt > 0 else np.zeros(3)
        self._last_pos = (tm, pos)
        if self.mocap_delay > 0:
            pos = pos + vel * self.mocap_delay  # the late position carried forward by its velocity
        return Reading(tm, pos, vel, R, gyro)


#: Two times closer than this fraction of a channel's sample period are the same instant for its schedule.
#: The simulation clock adds its step at every step and the sample clocks add their periods, so the two drift
#: apart by round-off that grows with the clock (from 0 in 0.1 ms steps: 6e-13 s at 6 s, 6e-11 s at 30 s):
#: with an absolute 1e-12 s a sample due at a step slipped to the next one, from 6.0 s of clock on in a pure
#: clock test, and after about a second of a robot's run (whose clock started at its orbit's, then some 3 s; now
#: some 10 s).
SAMPLE_TOL = 1e-3


def _tol(rate_hz: float) -> float:
    """The schedule's tolerance for a channel sampled at ``rate_hz`` (s): :data:`SAMPLE_TOL` of its period."""
    return SAMPLE_TOL / rate_hz


def _schedule(due: float, rate_hz: float, t: float, force: bool = False) -> tuple[bool, float]:
    """A channel sampled at ``rate_hz`` whose next sample is due at ``due``: whether it samples at time ``t``
    (or ``force``), and when it is next due after that (s)."""
    if force or t >= due - _tol(rate_hz):
        return True, max(due + 1.0 / rate_hz, t)
    return False, due


def _axis_angle(x: float, y: float, z: float):
    """(axis, angle) of the rotation vector (x, y, z) (any axis for a zero rotation)."""
    a = math.sqrt(x * x + y * y + z * z)
    return ((x / a, y / a, z / a) if a > 0 else (1.0, 0.0, 0.0)), a


def _axis_angle_quat(axis, angle: float):
    """The unit quaternion (w, x, y, z) of a rotation by ``angle`` (rad) about the unit ``axis``: what
    ``mujoco.mju_axisAngle2Quat`` gives, to the bit, without a call into MuJoCo per IMU sample."""
    if angle == 0:
        return 1.0, 0.0, 0.0, 0.0
    if math.isinf(angle):  # (math.sin raises where C's sin gives NaN: a diverged gyro, NaN as MuJoCo's)
        return (math.nan,) * 4
    s = math.sin(angle * 0.5)
    return math.cos(angle * 0.5), axis[0] * s, axis[1] * s, axis[2] * s


def _quat_mul(a, b):
    """The quaternion product a b (w, x, y, z), as ``mujoco.mju_mulQuat``; its terms are summed in the order of
    MuJoCo's AVX build (x86-64), pairwise, so that results there are unchanged to the bit (elsewhere they differ
    from MuJoCo's by round-off)."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return ((a0 * b0 - a1 * b1) + (-(a2 * b2) - a3 * b3),
            (a0 * b1 + a1 * b0) + (a2 * b3 - a3 * b2),
            (a0 * b2 - a1 * b3) + (a2 * b0 + a3 * b1),
            (a0 * b3 + a1 * b2) + (a3 * b0 - a2 * b1))


def _normalised(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return q[0] / n, q[1] / n, q[2] / n, q[3] / n


def _quat_to_matrix(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _rotvec_to_matrix(v):
    th = float(np.linalg.norm(v))
    if th < 1e-15:
        return np.eye(3)
    k = v / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def _heading(R: np.ndarray) -> float:
    """Yaw of the rotation R (z-y-x Euler angles: the heading of its x axis seen from above), rad."""
    return math.atan2(R[1, 0], R[0, 0])


def _yaw_error(heading: float, setpoint_yaw: float, limit: float) -> float:
    """The heading's error to the setpoint's yaw, wrapped to (-pi, pi] and clipped to +- ``limit`` (rad): what
    both controllers' yaw loops act on."""
    return min(max(math.remainder(heading - setpoint_yaw, 2 * math.pi), -limit), limit)


def _rpy_matrix(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return Rz @ Ry @ Rx


@dataclasses.dataclass(frozen=True)
class HoverGains:
    """Gains of :class:`CascadedHover`, as natural frequencies (Hz) and damping ratios of each loop.

    Attributes
    ----------
    rate_hz : float
        Controller rate, Hz (default: twice a wingbeat at 34 Hz; the robot's: four times,
        :meth:`for_variant`).
    position_hz, position_damping : float
        Horizontal position loop.
    position_integral_hz : float
        Integral action on horizontal position (1/s equivalent corner), Hz; 0 for none.
    altitude_hz, altitude_damping, altitude_integral_hz : float
        Vertical loop.
    attitude_hz, attitude_damping : float
        Roll and pitch loop.
    yaw_hz, yaw_damping : float
    yaw_error_limit_rad : float
        The heading error the yaw loop acts on is clipped to +- this, rad (a vehicle whose yaw moment the
        split cycle cannot null turns, and its tilt commands still point where it flies; the LQR's clip,
        ``LQRWeights.yaw_error_limit_rad``, is 1 rad).
    max_tilt_deg : float
        Largest commanded tilt, deg.
    max_vertical_accel : float
        Largest commanded vertical acceleration, m/s^2.
    integral_band_m : float
        Each axis's position error (the altitude's too) is integrated only while it is smaller than this, m
        (anti-windup; default 0.04, the robot's 0.10: :meth:`for_variant`).
    reference_hz : float
        Setpoint changes pass through a critically damped second-order reference model of this
        natural frequency, whose position, velocity and acceleration the position loop follows, Hz;
        0 for none (steps go straight in).
    """

    rate_hz: float = 68.0
    position_hz: float = 0.55
    position_damping: float = 1.5
    position_integral_hz: float = 0.15
    altitude_hz: float = 1.5
    altitude_damping: float = 1.0
    altitude_integral_hz: float = 0.2
    attitude_hz: float = 4.0
    attitude_damping: float = 1.5
    yaw_hz: float = 2.0
    yaw_damping: float = 1.0
    yaw_error_limit_rad: float = 0.3
    max_tilt_deg: float = 25.0
    max_vertical_accel: float = 4.0
    integral_band_m: float = 0.04
    reference_hz: float = 0.6

    @classmethod
    def for_variant(cls, variant: str, **overrides) -> "HoverGains":
        """The default gains of a vehicle variant, with ``overrides``.

        The robot's (motor-driven, passive pitch, behind its own sensors: ``Sensors.robot``, motion capture
        30 ms late) are the best of ``flapsim tune --controller cascaded --cases tilt:0,tilt:2,tilt:4,tilt:6,
        tilt:8,push:1,push:3,push:5,push:7,push:9`` (ten randomised robots, 1.5 s each, searched from the
        former robot gains, with the allocation on the nominal robot's derivatives), to the search's own six
        decimals: attitude 3.73 Hz with damping 1.55, position 0.581 Hz, altitude 1.01 Hz (README, "Hover").
        The position damping and integral are set by hand, 1.10 and 0.20 Hz, from 6 s flights of ten randomised
        robots: the search's (damping 1.63, integral 0.134 Hz) passed the hover tilt check (< 5 deg) on 4 of
        them, these on 7.  The search's cost weighs tilt by its RMS and did not see that; less damping let the
        gust scenario's headwind push further, and the faster integral gives that back (README, "Position
        damping").  The former ones (attitude 3.39 Hz with damping 1.38,
        position 0.595 Hz with damping 1.62, integral 0.135 Hz, altitude 1.08 Hz), the best of the default
        four cases on two robots, gave the nominal hover a max tilt of 4.5 deg where the search's gave 2.9 deg (both at
        68 Hz, both with the search's position damping), and
        passed on no randomised robot.  Earlier gains (attitude 2.5 Hz, position 0.6 Hz with damping 0.7,
        integral 0.4 Hz, from grids of 3 s hovers) flew the gust to 10.8 cm; earlier still (at the 0.1 ms
        step, in the setpoint's heading frame) a position damping of 1.5 rocked the robot by 24-32 deg.

        The robot's controller runs four times a wingbeat (136 Hz; the robot's voltage command takes effect
        when it is written).  At twice a wingbeat, with the same gains, the attitude loop's rate gain (72.5 1/s)
        is about one update's worth of correction per update, with the loop's delays (the readings'
        one-wingbeat mean, the motion capture's latency, the drive's response) on top: randomised seed 0
        grew an 8 Hz roll oscillation to 16.6 deg, and only rate gains within 56-64 1/s held it, which rocked
        other robots.  At 136 Hz it rocked by 2.2 deg, and no randomised robot by more than 3.0 deg (README,
        "Hover"; 2.8 and 4.2 deg with the search's position damping).  Since each robot's hover is levelled
        by its common split (``orbit.level``) no randomised robot rocks by more than 2.7 deg at 136 Hz, and
        seed 0 holds at twice a wingbeat too (2.7 deg over 3.5 s): the oscillation grew in its tilted hover.

        The robot integrates position errors up to 0.10 m (``integral_band_m``; the default 0.04 m).  The
        ``gust`` scenario's steady 0.3 m/s headwind pushes the nominal robot past 4 cm before its slow integral
        catches up; with a 0.04 m band the integral then stops for good.  Flown in that headwind alone for 4 s,
        the robot stays 8.6 cm downwind with the 0.04 m band and within 1.0 cm with 0.10 m (the mean over the
        last 0.5 s, ``tests/test_cascaded.py``).  With the 0.04 m band and the search's position damping the
        ``gust`` scenario took 5 of 10 randomised robots past 10 cm; with 0.10 m and the robot's every one stays
        within 5.7-8.7 cm (README, "Hover").  Transients past
        0.10 m still do not wind the integral up."""
        base = {"robot": {"rate_hz": CONTROL_RATE_HZ, "attitude_hz": 3.725707, "attitude_damping": 1.54896,
                          "position_hz": 0.580714, "position_damping": 1.10, "position_integral_hz": 0.20,
                          "altitude_hz": 1.005086, "integral_band_m": 0.10}
                }.get(variant, {})
        return cls(**{**base, **overrides})

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"controller gain {f.name} must be a number >= 0, got {v!r}")
        if self.rate_hz <= 0:
            raise ValueError("controller rate_hz must be positive")


class CascadedHover:
    """Position -> attitude -> wingbeat-input hover controller (see the module docstring)."""

    def __init__(self, gains: HoverGains | None = None, *, inertia=(4.6e-6, 4.3e-6, 3.0e-6), mass: float = 0.01245,
                 derivatives=None):
        """``inertia`` (kg m^2, about the body axes) and ``mass`` (kg) turn the loops' accelerations into moments
        and force.  ``derivatives``: the (4, 4) control derivatives the allocation inverts, d(F_z, M_x, M_y,
        M_z)/d(amplitude, differential, bias, split cycle) as :attr:`Trim.derivatives` (N and N m per unit of
        each input: per V for the robot's voltages, per rad for the idealised variants' angles, per cycle for
        the split cycle); None (default): those of the trim given to :meth:`reset`.
        ``sim.run`` gives the nominal robot's for a randomised one (the allocation designed on the nominal
        vehicle, as the LQR is; the drawn robot's own trim stays the feed-forward): on some seeds its own
        held-body derivatives give the amplitude, over its range, twice the split cycle's yaw moment (seeds 0
        and 2; under a thousandth of it on the nominal robot), and allocated through them the robot rocked by
        13-35 deg."""
        self.gains = gains or HoverGains()
        self.rate_hz = self.gains.rate_hz
        self.inertia = np.asarray(inertia, dtype=float)
        self.mass = float(mass)
        self.derivatives = None if derivatives is None else np.array(derivatives, dtype=float)
        if self.derivatives is not None:
            D = self.derivatives
            if D.shape != (4, 4):
                raise ValueError(f"CascadedHover derivatives must be a (4, 4) matrix, got shape {D.shape}")
            if not np.all(np.isfinite(D)):
                raise ValueError("CascadedHover derivatives must be finite, got a NaN or infinite entry")
            cond = np.linalg.cond(D)
            if cond > 1e12:
                raise ValueError(f"CascadedHover derivatives must be invertible, got condition number {cond:.3g}")

    def reset(self, trim: Trim, setpoint: Setpoint) -> None:
        self.trim = trim
        self._D = trim.derivatives if self.derivatives is None else self.derivatives
        self._alloc = np.linalg.inv(self._D)  # (F_z, M_x, M_y, M_z) -> inputs
        self._int = np.zeros(3)
        self._ref = None  # reference model state: position, velocity (m, m/s)
        self.last = {}

    def _allocate(self, wanted: np.ndarray) -> np.ndarray:
        """Input changes (amplitude, differential, bias, split cycle) for the wanted changes of thrust (N) and
        moments (N m), yaw last: where the split cycle saturates (a randomised robot's yaw moment can lie beyond
        its reach), the other three inputs are solved again with the split held at its limit, so that thrust,
        roll and pitch still get what they asked for (with the plain inverse the split's saturation left the
        cross-coupling it was to cancel in roll and pitch, and seeds 0 and 2 tumbled)."""
        du = self._alloc @ wanted
        c = self.trim.command
        lo, hi = c.input_range("split_cycle")  # (the robot's: narrowed by its trim's common split)
        raw = c.split_cycle + du[3]
        if raw < lo or raw > hi:  # (not a comparison of the clipped delta: that differs from du[3] at round-off)
            split = min(max(raw, lo), hi) - c.split_cycle
            D = self._D
            du[:3] = np.linalg.solve(D[:3, :3], wanted[:3] - D[:3, 3] * split)
            du[3] = split
        return du

    def _reference(self, sp: np.ndarray, start: np.ndarray, dt: float):
        """Position, velocity and acceleration of the reference model driven by the setpoint."""
        g = self.gains
        if g.reference_hz <= 0:
            return sp, np.zeros(3), np.zeros(3)
        if self._ref is None:
            self._ref = [start.copy(), np.zeros(3)]
        w = 2 * math.pi * g.reference_hz
        p, v = self._ref
        a = w * w * (sp - p) - 2 * w * v
        v = v + a * dt  # semi-implicit Euler, stable for w dt < 2
        p = p + v * dt
        self._ref = [p, v]
        return p, v, a

    def update(self, r: Reading, sp: Setpoint) -> WingbeatCommand:
        g = self.gains
        dt = 1.0 / self.rate_hz
        p_ref, v_ref, a_ref = self._reference(np.asarray(sp.position, dtype=float), r.position, dt)
        e = p_ref - r.position
        wp, wz = 2 * math.pi * g.position_hz, 2 * math.pi * g.altitude_hz
        # integrate only near the setpoint (anti-windup: no integral build-up during a large move)
        near = np.array([abs(e[0]) < g.integral_band_m, abs(e[1]) < g.integral_band_m, abs(e[2]) < g.integral_band_m])
        self._int += np.where(near, e, 0.0) * dt
        self._int = np.clip(self._int, -0.2, 0.2)
        ki = np.array([2 * math.pi * g.position_integral_hz * wp * wp] * 2 + [2 * math.pi * g.altitude_integral_hz * wz * wz])
        a = (np.array([wp * wp, wp * wp, wz * wz]) * e - np.array([2 * g.position_damping * wp] * 2
                                                                  + [2 * g.altitude_damping * wz]) * (r.velocity - v_ref)
             + ki * self._int + a_ref)
        a[2] = min(max(a[2], -g.max_vertical_accel), g.max_vertical_accel)
        max_a = G * math.tan(math.radians(g.max_tilt_deg))
        ah = np.hypot(a[0], a[1])
        if ah > max_a:
            a[:2] *= max_a / ah
        # desired attitude: tilt the thrust towards the desired horizontal acceleration, in the frame of the
        # measured heading; the heading's own error, clipped, goes to the yaw loop alone (as the LQR's: a robot
        # whose yaw moment the split cycle cannot null turns, and its tilt commands still point where it flies)
        R = r.rotation
        heading = _heading(R)
        cy, sy = math.cos(heading), math.sin(heading)
        ax_b, ay_b = cy * a[0] + sy * a[1], -sy * a[0] + cy * a[1]
        pitch_des = self.trim.body_pitch + math.atan2(ax_b, G + a[2])
        roll_des = -math.atan2(ay_b, G + a[2])
        R_des = _rpy_matrix(roll_des, pitch_des, heading)
        E = 0.5 * (R_des.T @ R - R.T @ R_des)
        e_R = np.array([E[2, 1], E[0, 2], E[1, 0]])  # attitude error, body frame
        e_R[2] += _yaw_error(heading, sp.yaw, g.yaw_error_limit_rad)
        wa, wy = 2 * math.pi * g.attitude_hz, 2 * math.pi * g.yaw_hz
        kp = np.array([wa * wa, wa * wa, wy * wy])
        kd = np.array([2 * g.attitude_damping * wa] * 2 + [2 * g.yaw_damping * wy])
        M = self.inertia * (-kp * e_R - kd * r.gyro)
        thrust = self.mass * (G + a[2]) / max(R[2, 2], 0.5) - self.trim.weight
        du = self._allocate(np.array([thrust, M[0], M[1], M[2]]))
        c = self.trim.command
        cmd = c.changed(amplitude=du[0], differential=du[1], bias=du[2], split_cycle=du[3])
        self.last = {"position_error_m": e, "attitude_error_rad": e_R, "moment_Nm": M, "thrust_N": thrust,
                     "roll_des": roll_des, "pitch_des": pitch_des}
        return cmd


class OpenLoop:
    """No feedback: the command it is reset with, always (the runner's: the robot's orbit command, else the
    trim's), to see how hover diverges."""

    rate_hz = 34.0

    def reset(self, trim: Trim, setpoint: Setpoint) -> None:
        self.trim = trim
        self.last = {}

    def update(self, r: Reading, sp: Setpoint) -> WingbeatCommand:
        return self.trim.command


class FreezeAfter:
    """A controller until ``t_off`` (s), then its last command, frozen: open loop from a controlled hover.

    The vehicle then leaves a state that feedback held (wake, servos and body on their flight motion); with
    :class:`OpenLoop` it flies without feedback from the start (the robot from its orbit, the idealised
    variants from the held-body release).
    """

    def __init__(self, inner, t_off: float):
        if not (math.isfinite(t_off) and t_off >= 0):
            raise ValueError(f"t_off must be a time >= 0 s, got {t_off!r}")
        self.inner, self.t_off, self.rate_hz = inner, float(t_off), inner.rate_hz
        self._frozen: WingbeatCommand | None = None

    def reset(self, trim: Trim, setpoint: Setpoint) -> None:
        self.inner.reset(trim, setpoint)
        self._t0 = None
        self._frozen = None
        self.last = {}

    def update(self, r: Reading, sp: Setpoint) -> WingbeatCommand:
        if self._t0 is None:
            self._t0 = r.t
        if self._frozen is None or r.t - self._t0 < self.t_off:  # still flying under feedback
            self._frozen = self.inner.update(r, sp)
        self.last = getattr(self.inner, "last", {})
        return self._frozen
