"""The robot's sensors (Flappy's: motion capture 200 Hz, 30 ms late, IMU 1 kHz with gyro noise and bias)."""

import math

import mujoco
import numpy as np
import pytest

from flapsim.hover.control import Sensors
from flapsim.hover.vehicle import Measurement

H = 1e-4  # the simulation step


def _stream(sensors, seconds, pos=lambda t: np.zeros(3), omega=np.zeros(3)):
    """Feed ``sensors`` a body at ``pos(t)`` rotating at constant body rate ``omega``; yield (t, true quat, sampled)."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for i in range(int(round(seconds / H))):
        t = i * H
        m = Measurement(t, pos(t), q.copy(), omega.copy(), np.zeros(3))
        yield t, q.copy(), sensors._sampled(m)
        mujoco.mju_quatIntegrate(q, omega, H)


def test_motion_capture_is_sampled_at_200_hz_and_arrives_30_ms_late():
    s = Sensors.robot(seed=0, position_noise=0.0, attitude_noise=0.0)
    for t, _, m in _stream(s, 0.2, pos=lambda t: np.array([t, 0.0, 0.0])):
        if t >= 0.035:
            sample_t = math.floor((t - 0.030 + 1e-9) / 0.005) * 0.005  # the newest 5 ms sample that has arrived
            assert m.position[0] == pytest.approx(sample_t, abs=1.5 * H), t


def test_gyro_bias_is_drawn_per_run_with_flappys_spread():
    b = np.array([Sensors.robot(seed=k).gyro_bias for k in range(3000)])
    np.testing.assert_allclose(b.std(axis=0), Sensors.ROBOT_GYRO_BIAS_SD, rtol=0.08)
    np.testing.assert_allclose(b.mean(axis=0), 0.0, atol=0.003)
    np.testing.assert_array_equal(Sensors.robot(seed=5).gyro_bias, Sensors.robot(seed=5).gyro_bias)


def test_gyro_noise_is_three_degrees_per_second_held_at_1_khz():
    s = Sensors.robot(seed=1)
    g = np.array([m.gyro for _, _, m in _stream(s, 1.0)])
    assert np.all(g[1:10] == g[0])  # held between the 1 ms samples
    samples = g[::10] - s.gyro_bias
    np.testing.assert_allclose(samples.std(axis=0), math.radians(3.0), rtol=0.1)


def test_the_estimator_takes_the_motion_captures_delay_out_of_the_attitude():
    """A body turning at 2 rad/s: the late motion capture alone lags by 2 rad/s x 30 ms = 60 mrad; the estimate
    (gyro propagated, corrected towards each late sample) stays within a few mrad of the truth."""
    omega = np.array([0.0, 0.0, 2.0])
    s = Sensors.robot(seed=2, position_noise=0.0, attitude_noise=0.0, gyro_noise=0.0, gyro_bias=np.zeros(3))
    worst = 0.0
    for t, q_true, m in _stream(s, 0.5, omega=omega):
        if t > 0.1:
            d = np.zeros(3)
            qi = np.zeros(4)
            mujoco.mju_negQuat(qi, q_true)
            qe = np.zeros(4)
            mujoco.mju_mulQuat(qe, qi, m.quaternion)
            mujoco.mju_quat2Vel(d, qe, 1.0)
            worst = max(worst, float(np.linalg.norm(d)))
    assert worst < 0.005, worst


def test_ideal_sensors_report_the_window_mean_without_noise():
    s = Sensors.ideal()
    for i in range(400):
        t = i * H
        s.sample(Measurement(t, np.array([t, 0.0, 0.0]), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3)))
    r = s.read(399 * H)
    # the mean of t over the last wingbeat's steps
    n = len(s._win)
    assert r.position[0] == pytest.approx(np.mean([(399 - k) * H for k in range(n)]), rel=1e-9)


def test_one_sample_standing_for_k_steps_is_k_samples_of_a_held_value():
    """The native runner samples the sensors once per stretch between their own sample times: a measurement
    counted for k steps must give the window mean of k equal measurements."""
    a, b = Sensors.ideal(), Sensors.ideal()
    rng = np.random.default_rng(3)
    t = 0.0
    for _ in range(60):
        k = int(rng.integers(1, 11))
        q = np.array([1.0, *rng.normal(0, 0.01, 3)])
        q /= np.linalg.norm(q)
        m = Measurement(t, rng.normal(0, 0.01, 3), q, rng.normal(0, 0.1, 3), np.zeros(3))
        a.sample(m, steps=k)
        for j in range(k):  # the same held values, one step at a time
            b.sample(Measurement(t + j * H, m.position, m.quaternion, m.gyro, m.accelerometer))
        t += k * H
    ra, rb = a.read(t), b.read(t)
    assert ra is not None and rb is not None
    # the windows differ only in where they cut a stretch (at most 10 steps of 294): the means within that
    np.testing.assert_allclose(ra.position, rb.position, atol=2e-3)
    np.testing.assert_allclose(ra.gyro, rb.gyro, atol=2e-2)


def test_sampled_sensors_say_when_they_next_sample_and_ideal_ones_that_they_sample_every_step():
    s = Sensors.robot(seed=0)
    assert Sensors.ideal().next_due() is None
    assert s.next_due() == pytest.approx(0.0, abs=1e-5)  # (less the schedule's tolerance, 1e-3 of a period)
    assert s.next_due() <= 0.0
    for t, _, _ in _stream(s, 0.0012):
        pass
    assert s.next_due() == pytest.approx(0.002, abs=2e-6)  # the IMU's next 1 kHz sample after 0.0011 s
    assert s.next_due() <= 0.002


def test_samples_stay_on_the_step_grid_over_long_runs():
    """MuJoCo's clock adds the step at every step and the sample clocks add their periods: the two drift apart
    with the clock (from 0: past 1e-12 s at about 6 s; a robot's run starts from its orbit's clock, some 3 s),
    and a sample due at a step slipped to the next one (a 10-step native stretch then split in two).  Clocked as MuJoCo's over 30 s of 0.1 ms steps, the
    1 kHz IMU and the 200 Hz motion capture sample at every 10th and 50th step, and never in between."""
    from flapsim.hover.control import _schedule

    t, imu, mocap = 0.0, 0.0, 0.0
    for i in range(300_000):
        taken, after = _schedule(imu, 1000.0, t)
        assert taken == (i % 10 == 0), (i, t, imu)
        imu = after if taken else imu
        taken, after = _schedule(mocap, 200.0, t)
        assert taken == (i % 50 == 0), (i, t, mocap)
        mocap = after if taken else mocap
        t += H  # (as mj_step: time += timestep)


def test_the_next_due_time_after_a_sample_is_what_the_sensors_say_once_it_is_in():
    """next_due(now): the runner flies the whole stretch after a sample at once; it must be the next time at
    which anything changes (a sample, an arrival), as the sensors report it once the sample is taken.  At odd
    rates the mocap, IMU and arrival times interleave in every order."""
    for rates in ((200.0, 1000.0), (170.0, 730.0), (333.0, 90.0), (50.0, 40.0)):
        s = Sensors.robot(seed=1, mocap_rate_hz=rates[0], imu_rate_hz=rates[1], mocap_delay=0.0137)
        t, changes = 0.0, 0
        while t < 0.12:
            predicted = s.next_due(now=t)
            held = (s._mocap, s._gyro, s._q_est)
            s._sampled(Measurement(t, np.zeros(3), np.array([1.0, 0, 0, 0]), np.ones(3), np.zeros(3)))
            assert s.next_due() == predicted, (rates, t)
            changes += held[0] is not s._mocap or held[1] is not s._gyro
            t = max(t + H, H * math.ceil(predicted / H - 1e-6))  # to the first step at or past the due time
        assert changes > 0.12 * min(rates)


def test_the_estimated_attitude_changes_only_at_the_imu_samples_and_mocap_arrivals():
    """The robot's estimator runs at its IMU's rate: between samples it holds its value, so that one reading
    per stretch between due times is what a per-step runner sees (the runner's native stretches)."""
    s = Sensors.robot(seed=2)
    prev, due = None, None
    for t, _, m in _stream(s, 0.1, omega=np.array([2.0, -1.0, 0.5])):
        if prev is not None and not np.array_equal(m.quaternion, prev):
            assert due <= t < due + H, t  # a change only at the first step at or past a due time
        prev, due = m.quaternion, s.next_due()


class _PerStep:
    """A stand-in viewer: the runner steps one at a time while one is open (nothing is shown)."""

    def __init__(self, m, d):
        pass

    def is_running(self):
        return True

    def sync(self):
        pass

    def close(self):
        pass


def test_the_stretch_runner_updates_the_controller_on_the_steps_a_per_step_run_does():
    """Native stretches between the sensors' sample times: the controller's updates land on the same steps as
    when the runner steps one at a time (the drive's clock after a stretch is where a single step leaves it)."""
    from flapsim import scenario as scenario_mod
    from flapsim.hover import sim

    sc = scenario_mod.load("hover")
    a = sim.run(sc, seconds=0.3)
    b = sim.run(sc, seconds=0.3, viewer={"launch": _PerStep, "slowdown": 1e-9})
    assert len(a.t) == len(b.t) > 15
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-9)


def test_a_push_at_the_start_is_part_of_the_release_on_the_native_step():
    """A push event at t = 0 (the validator allows it) flies on the native step: the kick moves the vehicle
    by about its velocity times the time, against the same run without it."""
    import dataclasses

    from flapsim import scenario as scenario_mod
    from flapsim.hover import sim

    sc = scenario_mod.load("hover")
    pushed = dataclasses.replace(sc, events=({"t": 0.0, "kind": "push", "velocity": (0.3, 0.0, 0.0)},))
    a, b = sim.run(sc, seconds=0.05), sim.run(pushed, seconds=0.05)
    dx = b.position[-1, 0] - a.position[-1, 0]
    assert dx == pytest.approx(0.3 * (b.t[-1] - b.t[0]), rel=0.3), dx


def test_the_estimators_quaternion_arithmetic_is_mujocos():
    """The IMU-rate estimator multiplies quaternions in Python floats (8,000 samples a 6 s flight, without a call
    into MuJoCo each): its product and axis-angle quaternion against MuJoCo's own, on random rotations."""
    from flapsim.hover.control import _axis_angle, _axis_angle_quat, _normalised, _quat_mul

    import platform

    # MuJoCo's x86-64 build multiplies quaternions with AVX, in the order _quat_mul keeps: the same bits there
    check = (np.testing.assert_array_equal if platform.machine().lower() in ("x86_64", "amd64")
             else lambda got, ref: np.testing.assert_allclose(got, ref, rtol=0, atol=1e-15))
    rng = np.random.default_rng(7)
    for _ in range(2000):
        a, b = rng.normal(size=4), rng.normal(size=4)
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        ref = np.zeros(4)
        mujoco.mju_mulQuat(ref, a, b)
        check(_quat_mul(tuple(a), tuple(b)), ref)
        v = rng.normal(size=3) * 10.0 ** rng.uniform(-7, 0)
        axis, angle = _axis_angle(*v)
        assert angle == pytest.approx(np.linalg.norm(v), rel=1e-15)
        ref = np.zeros(4)
        mujoco.mju_axisAngle2Quat(ref, v / np.linalg.norm(v), float(np.linalg.norm(v)))
        check(_axis_angle_quat(axis, angle), ref)
        np.testing.assert_allclose(_normalised(tuple(3.0 * a)), a, rtol=0, atol=1e-15)
    assert _axis_angle_quat(*_axis_angle(0.0, 0.0, 0.0)) == (1.0, 0.0, 0.0, 0.0)
    ref = np.zeros(4)  # a diverged gyro: NaN, as MuJoCo gives it (not Python's math domain error)
    mujoco.mju_axisAngle2Quat(ref, np.array([np.nan] * 3), np.inf)
    assert np.all(np.isnan(ref)) and np.all(np.isnan(_axis_angle_quat(*_axis_angle(np.inf, 0.0, 0.0))))


def test_the_gyro_bias_is_read_when_sampled_and_cannot_change_behind_the_sensors_back():
    bias = np.array([0.01, -0.02, 0.03])
    s = Sensors.robot(seed=0, gyro_noise=0.0, gyro_bias=bias)
    bias[:] = 0.0  # (the caller's array: the sensors keep their own copy)
    m = Measurement(0.0, np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(s._sampled(m).gyro, [0.01, -0.02, 0.03])
    with pytest.raises(ValueError):
        s.gyro_bias[0] = 1.0  # read-only
    s.gyro_bias = (0.5, 0.0, 0.0)  # a new bias: the next IMU sample has it
    m = Measurement(0.001, np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(s._sampled(m).gyro, [0.5, 0.0, 0.0])
    with pytest.raises(ValueError, match="gyro_bias"):
        s.gyro_bias = (0.0, np.nan, 0.0)


def test_a_vehicles_readout_is_its_measurement():
    """The runner's float readout (Sensors.take) reads what measure() does (Sensors.sample)."""
    from flapsim.hover.drive import VoltageCommand
    from flapsim.hover.vehicle import Hummingbird

    v = Hummingbird("robot", engine="python")
    v.reset(VoltageCommand(amplitude=8.8), position=(0.1, -0.2, 0.3), rpy=(0.1, 0.2, 0.3))
    for _ in range(30):
        v.step()
    m, (t, pos, quat, gyro) = v.measure(), v.readout()
    assert t == m.t
    np.testing.assert_array_equal(pos, m.position)
    np.testing.assert_array_equal(quat, m.quaternion)
    np.testing.assert_array_equal(gyro, m.gyro)
    assert np.linalg.norm(m.gyro) > 0  # (a moving body: the comparison is not of zeros)
    a, b = Sensors.robot(seed=4), Sensors.robot(seed=4)
    a.sample(m, steps=3)
    b.take(t, pos, quat, gyro, 3)
    assert a._win[-1] == b._win[-1] and a._sum == b._sum
