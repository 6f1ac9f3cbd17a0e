"""The robot's start on its free hover motion (flapsim.hover.orbit): against the held-body release, across
engines, under rigid motions, through the cache."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from flapsim import scenario as scenario_mod
from flapsim.hover import orbit, sim, trim_cache
from flapsim.hover.vehicle import Hummingbird

BEAT = 294  # steps in a 34 Hz wingbeat (the robot's timestep is 1/(34 x 294) s: robot.xml)


@pytest.fixture(scope="module")
def found():
    cfg = scenario_mod.load("hover").aero_config()
    return cfg, sim.trim_for("robot", cfg), sim.orbit_for("robot", cfg)


def _body(v):
    d = v.data
    return np.concatenate([d.qpos[:7], d.qvel[:6]]).copy()


def _fly(v, beats):
    """The body (torso position, quaternion, velocity, body rates) at the end of each of ``beats`` wingbeats."""
    out = []
    for _ in range(beats):
        if v.native is not None:
            v.fly(BEAT)
        else:
            for _ in range(BEAT):
                v.step()
        out.append(_body(v))
    return np.array(out)


def _tilt_change_deg(q0, q1):
    """Angle between the body z axes of quaternions q0 and q1, deg."""
    z = []
    for q in (q0, q1):
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, q)
        z.append(R.reshape(3, 3)[:, 2])
    return math.degrees(math.acos(min(1.0, float(z[0] @ z[1]))))


def test_from_the_orbit_the_robot_drifts_far_less_than_from_the_held_body_release(found):
    """With the command frozen, four wingbeats after the start: from the held-body release at the trim the body
    tips by tens of degrees (it had no recoil while held; measured 21.7 deg, its velocity changing by 118 mm/s);
    from the orbit by 2.1e-4 deg and 8.4e-3 mm/s (from the former 3 s settling flight's state 0.20 deg and
    15.9 mm/s)."""
    cfg, tr, orb = found
    v = Hummingbird("robot", config=cfg)
    orbit.start(v, orb, position=(0.0, 0.0, 0.3))
    b0 = _body(v)
    on = _fly(v, 4)[-1]
    v.reset(tr.command, position=(0.0, 0.0, 0.3), rpy=(0.0, tr.body_pitch, 0.0))
    v.hold(6, tr.command.frequency)
    v.release()
    h0 = _body(v)
    held = _fly(v, 4)[-1]
    tilt_on, tilt_held = _tilt_change_deg(b0[3:7], on[3:7]), _tilt_change_deg(h0[3:7], held[3:7])
    dv_on, dv_held = np.linalg.norm(on[7:10] - b0[7:10]), np.linalg.norm(held[7:10] - h0[7:10])
    print(f"four wingbeats: orbit {tilt_on:.2e} deg, {1000 * dv_on:.2e} mm/s; held release {tilt_held:.2f} deg, "
          f"{1000 * dv_held:.1f} mm/s")
    assert tilt_held > 10.0 and tilt_on < 0.01 and tilt_on < 0.1 * tilt_held, (tilt_on, tilt_held)
    assert dv_on < 1e-3 and dv_on < 0.3 * dv_held, (dv_on, dv_held)
    # the free robot hovers near upright, not at the held-body trim's pitch
    assert abs(orb.body_pitch) < math.radians(2.0) < abs(tr.body_pitch)


def test_the_orbit_repeats_itself_a_wingbeat_on_with_its_command_frozen(found):
    """The orbit is periodic to the settling flight's convergence: flown one wingbeat (294 steps, the robot's
    timestep divides the wingbeat) with its command frozen, the body's velocity, body rates and wing joint
    velocities come back to where they started (largest change of any component, measured: 1.6e-7 m/s,
    5.2e-5 rad/s and 3.5e-5 rad/s).  A settling flight as the former one (3 s under the default LQR weights,
    today's yaw limits included; orbit.SETTLE_S and orbit.SETTLE_LQR say why) ends in a state that moves by
    4.4e-3 m/s, 4.1e-2 and 3.9e-2 rad/s in the same wingbeat."""
    from flapsim.hover.linear import LQRHover, LQRWeights

    cfg, tr, orb = found

    def change(o):
        v = Hummingbird("robot", config=cfg)
        orbit.start(v, o, position=(0.0, 0.0, 0.3))
        q0 = v.data.qvel.copy()
        v.fly(BEAT)
        dq = v.data.qvel - q0
        return np.abs(dq[:3]).max(), np.abs(dq[3:6]).max(), np.abs(dq[6:]).max()

    lin, rates, wings = change(orb)
    assert lin < 1e-5 and rates < 1e-3 and wings < 1e-3, (lin, rates, wings)
    former = orbit.find(Hummingbird("robot", config=cfg, engine="native"), tr,
                        LQRHover(sim.linear_for("robot", cfg), LQRWeights()), seconds=3.0)
    f_lin, f_rates, f_wings = change(former)
    assert f_lin > 100 * lin and f_rates > 10 * rates and f_wings > 10 * wings, (f_lin, f_rates, f_wings)


def test_the_python_engine_starts_on_the_same_orbit_bit_for_bit(found):
    cfg, _, orb = found
    runs = []
    for engine in ("native", "python"):
        v = Hummingbird("robot", config=cfg, engine=engine)
        orbit.start(v, orb, position=(0.0, 0.0, 0.3))
        runs.append(_fly(v, 2))
    np.testing.assert_array_equal(runs[1], runs[0])


def test_a_moved_and_turned_start_flies_the_same_motion_moved_and_turned(found):
    """Rigid-motion invariance: started at another position and heading, the torso's path relative to its start,
    turned back by the heading, its body rates and its wings' joints are those of the plain start (the wake and
    drive states are body-relative; only the linear velocity and the free joint's warm start turn)."""
    cfg, _, orb = found
    psi = 1.0
    c, s = math.cos(psi), math.sin(psi)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    a = Hummingbird("robot", config=cfg)
    orbit.start(a, orb, position=(0.0, 0.0, 0.3))
    A = _fly(a, 3)
    b = Hummingbird("robot", config=cfg)
    orbit.start(b, orb, position=(0.5, -0.2, 1.0), rpy=(0.0, 0.0, psi))
    B = _fly(b, 3)
    np.testing.assert_allclose(B[:, :3] - [0.5, -0.2, 1.0], (Rz @ (A[:, :3] - [0.0, 0.0, 0.3]).T).T, atol=1e-12)
    np.testing.assert_allclose(B[:, 7:10], (Rz @ A[:, 7:10].T).T, atol=1e-11)
    np.testing.assert_allclose(B[:, 10:], A[:, 10:], atol=1e-10)
    np.testing.assert_allclose(b.data.qpos[7:], a.data.qpos[7:], atol=1e-11)
    # a roll offset is a rotation in body axes: the start's body z axis is tilted by it from the orbit's
    e = Hummingbird("robot", config=cfg)
    orbit.start(e, orb, position=(0.0, 0.0, 0.3), rpy=(math.radians(20.0), 0.0, 0.0))
    orbit.start(a, orb, position=(0.0, 0.0, 0.3))
    assert _tilt_change_deg(a.data.qpos[3:7], e.data.qpos[3:7]) == pytest.approx(20.0, abs=1e-9)


def test_the_orbit_round_trips_through_the_cache(found, tmp_path, monkeypatch):
    _, _, orb = found
    monkeypatch.setenv("FLAPSIM_CACHE_DIR", str(tmp_path))
    assert trim_cache.store_orbit("k" * 64, orb) is not None
    back = trim_cache.load_orbit("k" * 64, type(orb.command))
    assert back is not None and back.command == orb.command and back.wings == orb.wings
    np.testing.assert_array_equal(back.plugin, orb.plugin)
    for name in orbit.PARTS:
        np.testing.assert_array_equal(back.parts[name], orb.parts[name])
    assert (back.t0, back.body_pitch, back.seconds) == (orb.t0, orb.body_pitch, orb.seconds)
    assert trim_cache.load_orbit("j" * 64, type(orb.command)) is None  # another key


def test_orbit_refuses_what_it_cannot_start(found):
    cfg, tr, orb = found
    with pytest.raises(ValueError, match="the robot only"):
        orbit.start(Hummingbird("actuated", config=cfg), orb)
    with pytest.raises(ValueError, match="seconds"):
        orbit.find(Hummingbird("robot", config=cfg), tr, None, seconds=float("nan"))


def test_a_robot_run_starts_on_the_orbit_and_says_so():
    sc = scenario_mod.load("tilt")
    s = sim.run(sc, seconds=0.2).summary
    assert s["start"]["from"] == "orbit"
    a = sim.run(dataclasses.replace(sc, variant="actuated"), seconds=0.2).summary
    assert a["start"]["from"] == "held-body release"


def test_the_linear_model_from_the_orbit_agrees_with_the_held_one_on_the_unstable_mode(found):
    """Two identifications of the robot's hover: 32 one-wingbeat flights from held-body releases at the trim
    (what the LQR uses), and 32 three-wingbeat flights from the orbit.  Both find the unstable longitudinal
    oscillation, its period within 10 % of each other and its doubling within a factor of 2 (measured: held
    0.823 s and 0.339 s, orbit 0.843 s and 0.238 s; over one wingbeat from the orbit 0.945 s and 0.268 s: one
    wingbeat sees only the start of the motors' response to a changed voltage).  The orbit's model is about the
    orbit's command and pitch."""
    cfg, _, orb = found
    lon = ("x", "z", "vx", "vz", "pitch", "q")
    held, on = sim.linear_for("robot", cfg), sim.linear_for("robot", cfg, beats=3, about="orbit")
    assert held.about == "held" and on.about == "orbit"
    assert on.trim.command == orb.command and on.trim.body_pitch == orb.body_pitch
    h, o = (next(m for m in lm.modes(lon) if m.kind == "unstable oscillatory") for lm in (held, on))
    assert o.period_s == pytest.approx(h.period_s, rel=0.10), (o, h)
    assert 0.5 < o.time_s / h.time_s < 2.0, (o, h)
    assert "about the orbit" in on.report()
    with pytest.raises(ValueError, match="no orbit"):
        sim.linear_for("actuated", cfg, about="orbit")


@pytest.fixture(scope="module")
def frozen_growth(found):
    """The open_loop scenario with the orbit's command frozen from the start (open_loop_after_s = 0), and the
    unstable longitudinal modes of the linear models identified from the orbit (over three wingbeats) and from
    held-body releases."""
    sc = dataclasses.replace(scenario_mod.load("open_loop"), open_loop_after_s=0.0)
    g = sim.run(sc).summary["open_loop_growth"]
    lon = ("x", "z", "vx", "vz", "pitch", "q")
    on, held = (next(m for m in lm.modes(lon) if m.kind == "unstable oscillatory")
                for lm in (sim.linear_for(sc.variant, sc.aero_config(), beats=3, about="orbit"),
                           sim.linear_for(sc.variant, sc.aero_config())))
    return g, on, held


def test_frozen_on_the_orbit_the_robot_swings_at_the_linear_models_rate(frozen_growth):
    """Started on the orbit with its command frozen, the robot follows the linear model identified there: it
    leaves its hover in pitch (not in roll or yaw), as a growing swing whose period (from the pitch extrema) is
    within 5 % of the unstable longitudinal mode's and whose doubling is within 10 % (measured 0.843 s and
    0.236 s, the orbit's three-wingbeat model 0.843 s and 0.238 s); the period is within 5 % of the held
    model's too (0.823 s), whose doubling, 0.339 s, is slower.  From the former 3 s settling flight's state the
    robot tipped over in pitch before any swing showed (log-linear doubling 0.391 s)."""
    g, on, held = frozen_growth
    assert g["mode"] == "pitch", g
    assert g["method"] == "extrema", g
    assert g["period_s"] == pytest.approx(on.period_s, rel=0.05), (g, on)
    assert g["doubling_s"] == pytest.approx(on.time_s, rel=0.10), (g, on)
    assert g["period_s"] == pytest.approx(held.period_s, rel=0.05), (g, held)


def test_find_refuses_a_flight_that_did_not_hover_and_a_corrupt_cache_file_is_ignored(found, tmp_path, monkeypatch):
    """Without feedback the settling flight leaves its setpoint: find() says so instead of keeping a state that
    is not on the hover motion.  A truncated orbit file in the cache is ignored (computed again), not a crash."""
    from flapsim.hover.control import OpenLoop

    cfg, tr, orb = found
    with pytest.raises(ValueError, match="from its setpoint"):
        orbit.find(Hummingbird("robot", config=cfg), tr, OpenLoop(), seconds=1.0)
    monkeypatch.setenv("FLAPSIM_CACHE_DIR", str(tmp_path))
    f = trim_cache.store_orbit("k" * 64, orb)
    f.write_bytes(f.read_bytes()[:1000])
    assert trim_cache.load_orbit("k" * 64, type(orb.command)) is None


def test_a_shifted_orbit_flies_the_same_motion_from_another_clock(found):
    """shifted() moves every absolute time the state holds (the MjData's, the waveform's origin, the last step's,
    each wing's last step and reversal): started at t = 0 instead of about 10.2 s, the robot flies the same motion (to
    the round-off of times of another size), on either engine."""
    cfg, _, orb = found
    v0 = Hummingbird("robot", config=cfg)
    orbit.start(v0, orb)
    A = _fly(v0, 3)
    for engine in ("native", "python"):
        v = Hummingbird("robot", config=cfg, engine=engine)
        moved = orbit.shifted(orb, -orb.time, v.aero._arena.layout)
        orbit.start(v, moved)
        assert v.data.time == 0.0
        B = _fly(v, 3)
        np.testing.assert_allclose(B, A, atol=1e-9, err_msg=engine)
    with pytest.raises(AssertionError):  # (the wings' times matter: the MjData's time alone shifted is another motion)
        v = Hummingbird("robot", config=cfg)
        bad = dataclasses_replace(orb, parts={**orb.parts, "time": orb.parts["time"] * 0.0})
        orbit.start(v, bad)
        np.testing.assert_allclose(_fly(v, 3), A, atol=1e-9)


def dataclasses_replace(obj, **kw):
    return dataclasses.replace(obj, **kw)


def test_a_randomised_robot_that_needs_yaw_trim_settles_with_its_heading_held(found):
    """Randomised seed 7's yaw moment needs split cycle that a yaw error clipped at 0.3 rad, with its integral
    held within 0.3 rad s, cannot command (the LQR's yaw gain is about 0.12-0.13 per rad): with those former limits
    its settling flight from the held-body release turns away and keeps turning (measured: a turn a second),
    and does not settle.  With the limits at 1 rad and 1 rad s the same flight holds its heading and settles."""
    from flapsim.hover.linear import LQRHover, LQRWeights

    cfg = found[0]
    tr = sim.trim_for("robot", cfg, randomize=7)
    lm = sim.linear_for("robot", cfg)
    weights = LQRWeights()
    assert weights.yaw_error_limit_rad == 1.0 and weights.integral_yaw_limit_rad_s == 1.0
    v = Hummingbird("robot", config=cfg, randomize=7, engine="native")
    orb = orbit.find(v, tr, LQRHover(lm, weights), seconds=3.0)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, orb.parts["qpos"][3:7])
    assert abs(math.atan2(R[3], R[0])) < 0.3  # rad: its heading held (the setpoint's is 0)
    former = LQRWeights(yaw_error_limit_rad=0.3, integral_yaw_limit_rad_s=0.3)
    with pytest.raises(ValueError, match="from its setpoint"):
        orbit.find(Hummingbird("robot", config=cfg, randomize=7, engine="native"), tr, LQRHover(lm, former),
                   seconds=3.0)


def _pitch_model(theta0, slope, curve=0.0, fail_beyond=None):
    """A stand-in for orbit.find: an orbit whose mean body pitch is theta0 + slope c + curve c^2 (rad) for the
    trim's common split c, counting the flights (ValueError beyond ``fail_beyond``, as an unsettled flight)."""
    from flapsim.hover.drive import VoltageCommand

    flights = []

    def make(cmd):
        c = cmd.common_split
        return orbit.Orbit(parts={}, plugin=np.zeros(0), wings=slice(0, 0), command=cmd, t0=0.0,
                           body_pitch=theta0 + slope * c + curve * c * c, seconds=10.0)

    def fly(trim, start_from):
        assert start_from is last[0]  # (each flight starts on the orbit flown before it)
        flights.append(trim.command.common_split)
        if fail_beyond is not None and abs(trim.command.common_split) > fail_beyond:
            raise ValueError("after 10 s the robot is 9.0 cm from its setpoint")
        last[0] = make(trim.command)
        return last[0]

    cmd = VoltageCommand(amplitude=8.8, split_cycle=0.02)
    tr = dataclasses.make_dataclass("T", [("command", object)], frozen=True)(cmd)  # (level only carries the trim)
    last = [make(cmd)]
    return tr, last[0], fly, flights


def test_level_finds_the_common_split_that_zeroes_the_orbits_pitch_by_the_secant_method():
    """Against a pitch that is not linear in the common split, with a slope unlike the first guess's: within the
    tolerance in a few flights; an orbit already within it is kept as it is, without a flight."""
    tr, start, fly, flights = _pitch_model(math.radians(-4.0), -0.9, curve=2.0)
    out = orbit.level(fly, tr, start)
    assert abs(out.body_pitch) <= orbit.LEVEL_TOL and len(flights) <= 4  # (of at most 6)
    assert all(abs(b - a) <= orbit.LEVEL_MAX_STEP + 1e-15 for a, b in zip([0.0] + flights, flights))
    c = out.command.common_split
    assert math.radians(-4.0) - 0.9 * c + 2.0 * c * c == pytest.approx(out.body_pitch)
    assert out.command.split_cycle == 0.02 and out.command.amplitude == 8.8  # (only the common split moved)
    tr, start, fly, flights = _pitch_model(math.radians(0.3), -1.2)
    assert orbit.level(fly, tr, start) is start and flights == []


def test_level_keeps_the_yaw_reserve_and_the_least_tilted_orbit_when_it_cannot_level():
    """A robot that would need more common split than the yaw reserve leaves stops at the range's end (|c| =
    0.15 - |split| - reserve), with the orbit of least pitch; a settling flight that fails stops the search and
    the best orbit so far stays."""
    tr, start, fly, flights = _pitch_model(math.radians(9.0), -1.2)
    out = orbit.level(fly, tr, start)
    lim = 0.15 - 0.02 - orbit.YAW_RESERVE
    assert out.command.common_split == pytest.approx(lim) and max(abs(c) for c in flights) <= lim + 1e-15
    assert out.body_pitch == pytest.approx(math.radians(9.0) - 1.2 * lim)
    tr, start, fly, flights = _pitch_model(math.radians(-6.0), -1.2, fail_beyond=0.03)
    assert orbit.level(fly, tr, start) is start and len(flights) == 1


def test_a_randomised_robot_whose_pitch_stops_tilt_its_hover_flies_level_on_its_common_split(found):
    """Randomised seed 8's stops tilt its free hover by about -3 deg in pitch with the common split at 0; its
    orbit is levelled (within LEVEL_TOL) by a common split of about -0.04.  Flown from that orbit with the common
    split back at 0 (a settling flight as find's), it returns to about -3 deg: the split, not the search, levels
    it."""
    from flapsim.hover.linear import LQRHover, LQRWeights

    cfg = found[0]
    orb = sim.orbit_for("robot", cfg, randomize=8)
    assert abs(orb.body_pitch) <= orbit.LEVEL_TOL and orb.command.common_split < -0.02, (
        math.degrees(orb.body_pitch), orb.command.common_split)
    tr = sim.trim_for("robot", cfg, randomize=8)
    assert tr.command.common_split == 0.0  # (the held-body trim leaves it; the orbit's levelling sets it)
    undone = orbit.find(Hummingbird("robot", config=cfg, randomize=8, engine="native"), tr,
                        LQRHover(sim.linear_for("robot", cfg), LQRWeights(**orbit.SETTLE_LQR)),
                        start_from=orb)
    assert undone.command.common_split == 0.0
    assert math.degrees(undone.body_pitch) < -2.0, math.degrees(undone.body_pitch)  # (measured -3.0 deg)


def test_level_trim_false_flies_flappys_waveform_as_it_is(found):
    """``level_trim = false`` in a scenario: the robot starts on its orbit with the common split 0 (the orbit
    the levelling starts from), tilted by its stops; the default starts it on the levelled one."""
    sc = dataclasses.replace(scenario_mod.load("hover"), randomize_vehicle=True, seed=8, seconds=0.05)
    assert sc.level_trim is True
    flat = sim.run(dataclasses.replace(sc, level_trim=False)).summary["start"]
    levelled = sim.run(sc).summary["start"]
    assert flat["common_split"] == 0.0 and flat["body_pitch_deg"] < -2.0, flat  # (measured -3.04 deg)
    assert levelled["common_split"] < -0.02 and abs(levelled["body_pitch_deg"]) <= math.degrees(orbit.LEVEL_TOL)
    assert scenario_mod.from_dict({"level_trim": False}, source="t.toml").level_trim is False
