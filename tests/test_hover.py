"""The hummingbird robot: model, wingbeat inputs, trim, closed-loop hover scenarios, scenario files."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from flapsim import scenario as scenario_mod
from flapsim.hover import sim, trim
from flapsim.hover.control import HoverGains, Sensors
from flapsim.hover.vehicle import Hummingbird
from flapsim.hover.wingbeat import ModulatedWingbeat, WingbeatCommand
from flapsim.paths import model_path


# -- the model ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("variant, nu", [("actuated", 18), ("passive", 12)])
def test_model_counts_and_mass(variant, nu):
    """Purdue hummingbird robot: 12.45 g (torso 10.907 g, wings 0.7707 g each: flappy/urdf/fwmav/flapper_sc_nominal.urdf)."""
    m = mujoco.MjModel.from_xml_path(str(model_path(f"hummingbird/hummingbird{'' if variant == 'actuated' else '_passive'}.xml")))
    assert (m.nq, m.nv, m.nu, m.nbody, m.nsensor) == (13, 12, nu, 8, 4)
    assert m.body_subtreemass[1] == pytest.approx(12.45e-3, rel=1e-3)
    assert m.body_mass[m.body("torso").id] == pytest.approx(10.907e-3)
    assert m.body_mass[m.body("wing_left").id] == pytest.approx(0.0626e-3 + 0.7081e-3)
    np.testing.assert_allclose(m.body_inertia[m.body("torso").id], [4.2381e-6, 3.9702e-6, 2.44095e-6])
    assert m.key("hover").id == 0


def test_planform_reproduces_the_published_wing():
    """R = 70 mm, mean chord 21.2 mm, r11 = 0.4508, r22 = 0.2842 (flappy/envs/config/mav_config_list.json, entry 0); the tabulated outline to 1.5 %."""
    from flapsim.coupling import Aerodynamics

    m = mujoco.MjModel.from_xml_path(str(model_path("hummingbird/hummingbird.xml")))
    pf = Aerodynamics(m).wings[0].decl.wing.planform
    R = pf.R
    S = pf.area()
    assert R == pytest.approx(0.070)
    assert S / R == pytest.approx(0.0212, rel=0.015)
    assert pf.integrate(lambda r: pf.chord(r) * r, pf.r_root, R) / (S * R) == pytest.approx(0.4508, rel=0.015)
    assert pf.integrate(lambda r: pf.chord(r) * r * r, pf.r_root, R) / (S * R * R) == pytest.approx(0.2842, rel=0.015)


@pytest.mark.parametrize("variant", ["actuated", "passive"])
@pytest.mark.filterwarnings("ignore:flapsim. .* steps per wingbeat:RuntimeWarning")
def test_scenes_step_without_mujoco_warnings(variant):
    """Free flight at the default timestep for 10 wingbeats: no MuJoCo warning, no blow-up.

    (The passive wing reaches its hinge limits, where its trailing edge turns back
    more than twice a wingbeat; flapsim's resolution warning then counts those turns.)
    """
    hb = Hummingbird(variant)
    hb.reset(WingbeatCommand(amplitude=1.25))
    for _ in range(3000):  # 0.3 s
        hb.step()
    assert not any(w.number for w in hb.data.warning)
    assert np.all(np.isfinite(hb.data.qpos))


# -- wingbeat inputs ----------------------------------------------------------------------------------------
def test_modulated_wingbeat_derivatives_and_smooth_command_changes():
    pat = ModulatedWingbeat(WingbeatCommand(amplitude=1.0))
    h = 1e-5
    T = 1 / 34.0
    ts = np.arange(0, 4 * T, h)
    traj = []
    for k, t in enumerate(ts):
        if k == len(ts) // 3:
            pat.command(WingbeatCommand(amplitude=1.2, differential=0.1, bias=0.05, split_cycle=0.05, frequency=34.0,
                                        pitch_amplitude=0.6))
        traj.append([pat(t)[side][key] for side in ("left", "right") for key in ("theta", "beta")])
    traj = np.array(traj)  # (n, 4, 3)
    for j in range(4):
        q, qd, qdd = traj[:, j, 0], traj[:, j, 1], traj[:, j, 2]
        fd = np.gradient(q, h)
        fdd = np.gradient(qd, h)
        assert np.max(np.abs(fd[2:-2] - qd[2:-2])) < 1e-3 * np.max(np.abs(qd))
        assert np.max(np.abs(fdd[2:-2] - qdd[2:-2])) < 2e-3 * np.max(np.abs(qdd))
        assert np.max(np.abs(np.diff(q))) < 0.01  # no jumps at the command change


def test_split_cycle_lengthens_one_half_stroke():
    s = 0.08
    pat = ModulatedWingbeat(WingbeatCommand(amplitude=1.0, split_cycle=s))
    ts = np.linspace(0, 1 / 34.0, 20001)[1:]
    rate = np.array([pat(t)["left"]["theta"][1] for t in ts])
    front_reversal = ts[np.flatnonzero(np.diff(np.sign(rate)) > 0)[0]]  # forward stroke ends: rate goes - to +
    d = s
    for _ in range(50):  # the warp's mid-cycle reversal: d = s (1 + cos 2 pi d) / 2
        d = s * (1 + math.cos(2 * math.pi * d)) / 2
    assert front_reversal * 34.0 == pytest.approx(0.5 + d, abs=1e-4)
    assert d > 0.9 * s  # the forward stroke does last longer


@pytest.mark.parametrize("kwargs", [dict(amplitude=2.0), dict(split_cycle=0.2), dict(frequency=-1.0),
                                    dict(amplitude=1.5, bias=0.3), dict(pitch_amplitude=1.0)])
def test_wingbeat_limits(kwargs):
    with pytest.raises(ValueError, match="wingbeat"):
        WingbeatCommand(**kwargs)
    sat = WingbeatCommand.saturated(**kwargs)  # the controller's output stage: the nearest allowed command
    assert sat.amplitude + abs(sat.differential) / 2 + abs(sat.bias) <= 1.63


def test_controller_output_saturates():
    c = WingbeatCommand(amplitude=1.4, bias=0.1).changed(amplitude=0.5, split_cycle=-1.0)
    assert c.split_cycle == -0.1 and c.amplitude + c.bias <= 1.63 and c.bias == 0.1
    with pytest.raises(ValueError, match="unknown wingbeat input"):
        WingbeatCommand.saturated(thrust=1.0)


# -- trim -------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def trimmed():
    sc = scenario_mod.load("hover")
    assert sc.variant == "robot"
    return sim.trim_for(sc.variant, sc.aero_config())


def test_trim_balances_the_weight(trimmed):
    """The default vehicle is the robot: its trim is a voltage (within Flappy's 18 V supply), to its tolerance
    (0.5 % of the weight, trim.TRIM_TOLERANCE: its evaluations fly two wingbeats free on pitch stops met at
    MuJoCo's steps); the trim accepts up to ten times the tolerance when Newton's method stalls there."""
    assert np.max(np.abs(trimmed.residual[:3])) < 0.05 * trimmed.weight
    assert np.max(np.abs(trimmed.residual[3:])) < 0.05 * trimmed.weight * 0.01
    assert 0.0 < trimmed.command.amplitude < 18.0


def test_symmetric_flapping_gives_no_roll_or_yaw_moment():
    """On the mirror-symmetric idealised vehicle (the robot's torso is not quite: its centre of mass sits
    0.8 um off the plane of symmetry, flapper_sc_nominal.urdf, which gives it a 1e-7 N m roll moment)."""
    hb = Hummingbird("actuated")
    trimmed = sim.trim_for("actuated", scenario_mod.load("hover").aero_config())
    M = trim.mean_wrench(hb, trimmed.command, body_pitch=trimmed.body_pitch, free=False)
    pitch_scale = abs(trimmed.derivatives[2, 2]) * 0.01  # the pitch moment of 0.01 rad of bias
    assert abs(M[3]) < 1e-9 * pitch_scale and abs(M[5]) < 1e-9 * pitch_scale
    # ... and a differential amplitude does roll it (the check can fail)
    M = trim.mean_wrench(hb, dataclasses.replace(trimmed.command, differential=0.05), body_pitch=trimmed.body_pitch,
                         free=False)
    assert abs(M[3]) > 100 * pitch_scale * 1e-3


@pytest.mark.parametrize("variant", ["robot", "actuated"])
def test_joint_limit_margin_matches_a_numpy_reference_and_keeps_a_nan(variant):
    """The flight loop's float-only margin against the plain numpy formula, on joints moved to random angles
    (some beyond their limits); a NaN angle (a diverged state) gives NaN, not a margin from the other joints."""
    hb = Hummingbird(variant)
    rng = np.random.default_rng(4)
    lo, hi = hb._limit_rng[:, 0], hb._limit_rng[:, 1]
    for _ in range(20):
        q = rng.uniform(lo - 0.2, hi + 0.2)
        hb.data.qpos[hb._limit_adr] = q
        assert hb.joint_limit_margin() == pytest.approx(float(np.min(np.minimum(q - lo, hi - q))), abs=1e-15)
    for k in range(len(hb._limit_adr)):
        hb.data.qpos[hb._limit_adr] = 0.5 * (lo + hi)
        hb.data.qpos[hb._limit_adr[k]] = np.nan
        assert math.isnan(hb.joint_limit_margin())


# -- hover scenarios --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def flown():
    return {name: sim.run(scenario_mod.load(name)) for name in ("tilt", "push", "gust", "step", "open_loop")}


@pytest.mark.slow
def test_default_hover_six_seconds():
    """After 1 s: position error RMS < 2 cm and tilt < 5 deg over the next 5 s, full model."""
    r = sim.run(scenario_mod.load("hover"))
    s = r.summary
    assert s["sim_s"] == pytest.approx(6.0)
    assert s["position_rms_m"] < 0.02
    assert s["max_tilt_deg"] < 5.0


def test_attitude_spread_against_a_cone_of_known_angles():
    """Body z axes on a cone of half-angle b about a direction tilted a from the vertical (evenly spaced
    round it): the mean direction is the cone's axis, so the mean tilt is a and the largest rocking b."""
    a, b = math.radians(8.0), math.radians(3.0)
    axis = np.array([math.sin(a), 0.0, math.cos(a)])
    e1, e2 = np.array([math.cos(a), 0.0, -math.sin(a)]), np.array([0.0, 1.0, 0.0])
    phi = np.linspace(0.0, 2 * math.pi, 36, endpoint=False)
    up = (math.cos(b) * axis + math.sin(b) * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2))
    got = sim._attitude_spread(up)
    assert got["mean_tilt_deg"] == pytest.approx(8.0, abs=1e-9)
    assert got["max_rocking_deg"] == pytest.approx(3.0, abs=1e-9)
    assert sim._attitude_spread(np.zeros((0, 3))) == {"mean_tilt_deg": None, "max_rocking_deg": None}


def test_the_controller_runs_at_fixed_wingbeat_phases():
    """The controller's updates are locked to the wingbeat (the robot's LQR four times a beat at 136 Hz and
    34 Hz; twice at 68 Hz), so their phase against the stroke reversals cannot drift however long the run."""
    r = sim.run(dataclasses.replace(scenario_mod.load("hover"), seconds=1.0))
    s = r.summary
    assert s["controller_updates_per_wingbeat"] == 4
    assert s["controller_phase_spread"] < 0.02  # (0.0068 measured: half a step of the 73.5 between updates)
    assert len(r.t) == pytest.approx(4 * 34 * 1.0, abs=2)
    r = sim.run(dataclasses.replace(scenario_mod.load("hover"), seconds=1.0, lqr={"rate_hz": 68.0}))
    assert r.summary["controller_updates_per_wingbeat"] == 2 and r.summary["controller_phase_spread"] < 0.02
    assert len(r.t) == pytest.approx(2 * 34 * 1.0, abs=2)


@pytest.mark.slow
def test_a_sixty_second_hover_stays_level_and_its_lift_periodic():
    """60 s of the default hover: tilt below 5 deg after settling all the way, and the per-wingbeat mean lift
    the same in every tenth of the run (the wake settled; formerly the pitch drifted to 12-17 deg after 24 s
    as the controller's step-counted updates drifted through the command latch)."""
    r = sim.run(scenario_mod.load("hover"), seconds=60.0)
    after = r.t >= 1.0
    assert np.max(r.tilt_deg[after]) < 5.0
    bl = r.beat_lift[34:]
    tenths = bl[: len(bl) // 10 * 10].reshape(10, -1).mean(axis=1)
    assert np.ptp(tenths) < 0.005 * np.mean(tenths), tenths
    weight = 12.45e-3 * 9.81
    assert np.mean(tenths) == pytest.approx(weight, rel=0.02)


def test_the_default_is_the_robot_behind_its_own_sensors_on_lqr_within_its_supply(flown):
    """Issue 12's acceptance applies to this default: the robot, its sensors (30 ms late motion capture, noisy
    IMU with a bias), LQR; the waveform's peak voltage never beyond the 18 V supply in any scenario."""
    for name, r in flown.items():
        s = r.summary
        assert (s["variant"], s["sensors"]) == ("robot", "robot"), name
        if name != "open_loop":
            assert s["controller"] == "LQRHover", name
        assert s["peak_motor_voltage_V"] <= s["supply_V"], name


def test_tilt_and_push_recover_within_5_cm_in_1_5_s(flown):
    for name, t_event in (("tilt", 0.0), ("push", 0.5)):
        s = flown[name].summary
        assert s["settle_s"] - t_event < 1.5, name
        assert s["position_max_m"] < 0.05, name
        assert s["min_joint_limit_margin_rad"] > 0.0, name


def test_gust_stays_within_10_cm(flown):
    r = flown["gust"]
    err = np.linalg.norm(r.position - r.setpoint, axis=1)
    assert np.max(err[r.t >= 0.5]) < 0.10


def test_step_moves_to_the_new_setpoint(flown):
    """0.1 m sideways: within 2 cm of the new setpoint 2.5 s later, overshoot under 20 %, no joint limits.

    (Measured: 14 % through the controller's reference model; a raw step overshot by 22 %, the
    attitude loop's lag making the position loop underdamped.)
    """
    r = flown["step"]
    assert r.setpoint[-1, 0] == pytest.approx(0.1)
    after = r.t > 0.5
    assert np.linalg.norm(r.position[-1] - r.setpoint[-1]) < 0.02
    assert np.max(r.position[after, 0]) < 0.12
    assert flown["step"].summary["min_joint_limit_margin_rad"] > 0


def test_open_loop_hover_diverges_in_pitch(flown):
    """Insect hover is unstable without feedback (Sun & Xiong 2005, J. Exp. Biol. 208:447): with the command frozen after a flying
    hover the vehicle runs away in pitch; before the freeze the controller held it."""
    r = flown["open_loop"]
    assert np.max(np.abs(r.rpy_deg[:, 1])) > 20.0
    g = r.summary["open_loop_growth"]
    # the robot tumbles; which attitude is read as running away first moves with its trim's round-off scatter
    assert g["mode"] in ("pitch", "yaw", "roll"), g
    before = r.t < 1.0
    assert np.max(np.abs(r.rpy_deg[before, 1])) < 10.0
    assert flown["tilt"].summary["max_tilt_deg"] < 20.0


def test_open_loop_swings_with_the_linear_models_unstable_mode(flown):
    """From the command frozen after 1 s of LQR behind the robot's noisy, late sensors the robot swings in pitch
    with its linear model's unstable longitudinal mode, at three seeds of the noise (measured: periods 0.721,
    0.772 and 0.868 s, doubling 0.230, 0.235 and 0.215 s; the held model's 0.823 s and 0.339 s).  With the LQR
    twice a wingbeat this was a strict xfail: seed 0 tipped over in pitch without a swing."""
    sc = scenario_mod.load("open_loop")
    lin = next(m for m in sim.linear_for(sc.variant, sc.aero_config()).modes(
        ("x", "z", "vx", "vz", "pitch", "q")) if m.kind == "unstable oscillatory")
    for seed in (0, 1, 2):  # (the sensors' noise and bias: a swing that is not one seed's luck)
        r = flown["open_loop"] if seed == 0 else sim.run(dataclasses.replace(sc, seed=seed))
        g = r.summary["open_loop_growth"]
        assert g["method"] == "extrema", (seed, g)
        assert 0.5 < g["period_s"] / lin.period_s < 2.0, (seed, g, lin)
        assert 0.5 < g["doubling_s"] / lin.time_s < 2.0, (seed, g, lin)


def test_same_scenario_and_seed_give_identical_trajectories():
    sc = dataclasses.replace(scenario_mod.load("hover"), seconds=0.25, position_noise_m=1e-3, gyro_noise_rad_s=0.01)
    a, b = sim.run(sc), sim.run(sc)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.commands, b.commands)
    c = sim.run(dataclasses.replace(sc, seed=1))
    assert not np.array_equal(a.commands, c.commands)


def test_a_user_controller_plugs_in():
    class Hold:
        rate_hz = 34.0

        def __init__(self):
            self.calls = 0

        def reset(self, trim_, setpoint):
            self.trim = trim_

        def update(self, reading, setpoint):
            self.calls += 1
            return self.trim.command

    ctl = Hold()
    r = sim.run(dataclasses.replace(scenario_mod.load("hover"), seconds=0.2), controller=ctl)
    assert ctl.calls == pytest.approx(0.2 * 34, abs=1)
    assert r.summary["sim_s"] == pytest.approx(0.2, abs=1.5e-4)  # (whole steps of the model's timestep)


def test_a_user_controller_that_builds_its_commands_afresh_keeps_the_trims_common_split(monkeypatch):
    """A levelled randomised robot (seed 8: its orbit's common split about -0.04) under a controller that returns
    VoltageCommand(...) of its own, without the common split: every command the drive gets carries the trim's,
    and the run says so once."""
    from flapsim.hover.drive import VoltageCommand, VoltageDrive

    class Fresh:
        rate_hz = 136.0

        def reset(self, trim_, setpoint):
            self.trim = trim_

        def update(self, reading, setpoint):
            c = self.trim.command
            return VoltageCommand(amplitude=c.amplitude, differential=c.differential, bias=c.bias,
                                  split_cycle=c.split_cycle)

    sc = dataclasses.replace(scenario_mod.load("hover"), randomize_vehicle=True, seed=8, seconds=0.1)
    sim.orbit_for("robot", sc.aero_config(), randomize=8)  # (found before the drive is watched: its settling
    seen = []                                               # flights command the drive too)
    real = VoltageDrive.command
    monkeypatch.setattr(VoltageDrive, "command", lambda self, cmd: (seen.append(cmd), real(self, cmd))[1])
    with pytest.warns(RuntimeWarning, match="trim settings, not control inputs"):  # (said once, not per update)
        r = sim.run(sc, controller=Fresh())
    c = r.summary["start"]["common_split"]
    assert c < -0.02 and len(seen) >= 10
    assert all(cmd.common_split == c for cmd in seen)


@pytest.mark.filterwarnings("ignore:flapsim. .* steps per wingbeat:RuntimeWarning")
def test_passive_pitch_variant_trims_and_runs_stably():
    sc = scenario_mod.load("hover_passive")
    tr = sim.trim_for(sc.variant, sc.aero_config())
    assert np.max(np.abs(tr.residual[:3])) < 0.005 * tr.weight
    r = sim.run(dataclasses.replace(sc, seconds=0.3))
    assert np.all(np.isfinite(r.position))


@pytest.mark.slow
def test_passive_pitch_variant_hovers_under_lqr_with_its_stops_holding():
    """The passive hinge rests on its stops each stroke; stiff stops hold it there (MuJoCo's default 20 ms limit
    time constant let the wing pass 0.37 rad beyond), and LQR with the command lag modelled holds the hover."""
    sc = scenario_mod.load("hover_passive")
    assert sc.controller_kind == "lqr"
    hb = Hummingbird("passive")
    r = sim.run(dataclasses.replace(sc, seconds=2.0))
    s = r.summary
    assert s["position_max_m"] < 0.03 and s["max_tilt_deg"] < 8.0, s
    m = hb.model
    pitch = m.joint("pitch_left")
    lo, hi = m.jnt_range[pitch.id]
    assert hi - lo == pytest.approx(2 * 0.7854, abs=1e-3)
    assert float(m.jnt_solref[pitch.id, 0]) <= 1e-3  # the stiff stops of the model file


def test_sensors_validate():
    with pytest.raises(ValueError, match="delay"):
        Sensors(delay=-1.0)
    with pytest.raises(ValueError, match="gain"):
        HoverGains(attitude_hz=float("nan"))


# -- scenario files -----------------------------------------------------------------------------------------
def test_every_shipped_scenario_loads():
    for name in scenario_mod.SCENARIOS:
        assert scenario_mod.load(name).name == name


@pytest.mark.parametrize(
    "data, words",
    [
        ({"secnds": 1.0}, r"unknown key\(s\) \['secnds'\]"),
        ({"start": {"position": [0, 0, 1]}}, r"\[start\]: unknown key\(s\) \['position'\]"),
        ({"seconds": -1.0}, "seconds must be a number in"),
        ({"seconds": "6"}, "seconds must be a number"),
        ({"variant": "quadrotor"}, "variant must be"),
        ({"start": {"rpy_deg": [0, 100, 0]}}, r"start.rpy_deg values must lie in"),
        ({"start": {"position_m": [0, 0]}}, "three numbers"),
        ({"controller": {"attitude_hz": -2.0}}, "controller.attitude_hz"),
        ({"controller": {"attitude_gain": 2.0}}, r"\[controller\]: unknown key"),
        ({"sensors": {"delay_s": 5.0}}, "sensors.delay_s"),
        ({"aero": {"components": ["quasi_steady", "viscous"]}}, r"unknown \['viscous'\]"),
        ({"aero": {"kutta_fraction": 2.0}}, "kutta_fraction"),
        ({"events": [{"t": 1.0, "kind": "explode"}]}, r"events\[0\].kind must be"),
        ({"events": [{"t": 1.0, "kind": "push", "velocity_m_s": [0, 0, 0], "force": 1}]}, r"events\[0\]: unknown"),
        ({"wind": {"gust": [1, 0, 0]}}, r"\[wind\]: unknown key"),
        ({"open_loop": "yes"}, "open_loop must be true or false"),
        ({"level_trim": 1}, "level_trim must be true or false"),
    ],
)
def test_bad_scenarios_are_rejected_with_the_key_named(data, words):
    with pytest.raises(scenario_mod.ScenarioError, match=words):
        scenario_mod.from_dict(data, source="test.toml")


def test_scenario_files_are_parsed_not_executed(tmp_path):
    bad = tmp_path / "evil.toml"
    bad.write_text('name = "__import__(\'os\').system(\'false\')"\nseconds = 0.1\n')
    sc = scenario_mod.load(bad)
    assert sc.name.startswith("__import__")  # just a string
    broken = tmp_path / "broken.toml"
    broken.write_text("seconds = = 1\n")
    with pytest.raises(scenario_mod.ScenarioError, match="not valid TOML"):
        scenario_mod.load(broken)
    with pytest.raises(scenario_mod.ScenarioError, match="no scenario file"):
        scenario_mod.load("nonexistent")


def test_hover_cli_prints_the_summary_and_the_open_loop_swing(capsys):
    from flapsim.cli import main

    assert main(["hover", "open_loop", "--seconds", "3.5"]) == 0
    out = capsys.readouterr().out
    assert "[controller: FreezeAfter]" in out
    assert "open loop" in out and "doubl" in out  # the growth line, however it was read
    assert main(["hover", "no_such_scenario"]) == 2
    assert "no scenario file" in capsys.readouterr().err


def test_the_cascaded_controller_holds_the_robot_behind_its_own_sensors():
    """Behind the robot's sensors (motion capture 30 ms late) the cascaded controller's robot gains hold the
    hover (measured over 6 s: RMS 0.73 cm, max tilt 2.1 deg, rocking 1.9 deg; with the tune's position damping
    0.83 cm and 2.3 deg; the gains before them 1.21 cm, 4.5 deg at 68 Hz; earlier gains rocked it by 8 deg at RMS
    1.4 cm, and a position damping of 1.5, at the 0.1 ms step, by 24-32 deg)."""
    sc = dataclasses.replace(scenario_mod.load("hover"), controller_kind="cascaded", seconds=3.0)
    s = sim.run(sc).summary
    assert s["controller"] == "CascadedHover" and s["sensors"] == "robot"
    assert s["position_rms_m"] < 0.02 and s["max_rocking_deg"] < 7.0, s
