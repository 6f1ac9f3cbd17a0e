"""The Purdue hummingbird robot as built (models/mjcf/hummingbird/robot.xml), against its own files.

Numbers from purdue-biorobotics/flappy: flappy/urdf/fwmav/flapper_sc_nominal.urdf (masses, inertias, frames),
flappy/envs/config/mav_config_list.json entry 0 (stroke-plane offset, shoulder width, spring, stops, motor),
flappy/envs/fwmav/fwmav.py (the motor law), flappy/envs/controllers/arc_xy_arc_z.py (the thrust fit).
"""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from flapsim.aero import AeroConfig
from flapsim.hover import sim
from flapsim.hover.drive import SUPPLY_V, VoltageCommand, VoltageDrive, waveform
from flapsim.hover.vehicle import Hummingbird
from flapsim.paths import model_path

ROBOT = str(model_path("hummingbird/robot.xml"))
# the motor, config entry 0
K_T, N, ETA, R_OHM, J_M, B_M, F_C = 1.75e-3, 10, 0.85, 12.4, 7.03e-10, 9.74e-9, 2e-5


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(ROBOT)


def test_masses_frames_and_the_leading_edge_hardware_on_the_stroke_joint(model):
    m = model
    assert m.body_subtreemass[m.body("torso").id] == pytest.approx(12.4481e-3, rel=1e-6)  # URDF total
    assert m.body_mass[m.body("torso").id] == pytest.approx(10.9067e-3)
    for side, s in (("left", 1), ("right", -1)):
        le, wing = m.body(f"stroke_{side}"), m.body(f"wing_{side}")
        assert m.body_mass[le.id] == pytest.approx(0.7081e-3) and m.body_mass[wing.id] == pytest.approx(0.0626e-3)
        # the 0.7081 g hardware moves with the stroke joint only: the pitch joint's body is the membrane
        assert m.jnt_bodyid[m.joint(f"stroke_{side}").id] == le.id
        assert m.jnt_bodyid[m.joint(f"pitch_{side}").id] == wing.id
        np.testing.assert_allclose(m.body_pos[le.id], [0.0, s * 13.95e-3, 23.7357e-3])  # shoulder, stroke plane
        assert m.jnt_stiffness[m.joint(f"stroke_{side}").id] == pytest.approx(0.0133)
        np.testing.assert_allclose(m.jnt_range[m.joint(f"stroke_{side}").id], [-1.63, 1.63])
        np.testing.assert_allclose(m.jnt_range[m.joint(f"pitch_{side}").id], [math.pi / 2 - 0.7854, math.pi / 2 + 0.7854],
                                   atol=1e-4)
        assert m.jnt_stiffness[m.joint(f"pitch_{side}").id] == 0.0  # a free hinge


def test_the_actuator_is_the_dc_motor_law_through_its_gear(model):
    """torque = N eta (K_t i - J_m N qddot - b_m N qdot - f_c sign qdot), i = (V - K_t N qdot) / R
    (Flappy's Actuator): the voltage and back-EMF terms in the actuator, the rest in the joint."""
    m = model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    act = m.actuator("motor_left").id
    dof = int(m.jnt_dofadr[m.joint("stroke_left").id])
    for _ in range(5):
        V, qd = rng.uniform(-18, 18), rng.uniform(-300, 300)
        d.ctrl[act], d.qvel[dof] = V, qd
        mujoco.mj_forward(m, d)
        expect = N * ETA * K_T * (V - K_T * N * qd) / R_OHM
        assert d.actuator_force[act] == pytest.approx(expect, rel=1e-4)
    assert m.dof_armature[dof] == pytest.approx(J_M * N * N * ETA, rel=1e-4)
    assert m.dof_frictionloss[dof] == pytest.approx(F_C * N * ETA + 1e-9, rel=1e-4)
    assert m.dof_damping[dof] == pytest.approx(B_M * N * N * ETA + 8e-9, rel=1e-3)
    np.testing.assert_allclose(m.actuator_ctrlrange[act], [-SUPPLY_V, SUPPLY_V])


def test_the_stroke_spring_resonates_near_the_drive_frequency(model):
    """sqrt(k / I) with I the stroke degree of freedom's inertia (hardware, membrane, reflected rotor), in vacuum:
    the robot is driven at its 34 Hz resonance (the air's added mass lowers it further)."""
    m = model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    dof = int(m.jnt_dofadr[m.joint("stroke_left").id])
    f = math.sqrt(0.0133 / (M[dof, dof])) / (2 * math.pi)
    assert 33.0 < f < 40.0, f


def test_the_native_steps_drive_is_the_python_waveform():
    """native.drive_step (what MuJoCo's plugin runs each step, and what flapsim bench times alone) against
    drive.waveform over two periods, with a time origin, split cycle and clipping."""
    from flapsim.coupling.native import NS, S, drive_step

    st = np.zeros(NS)
    for cmd, t0 in ((VoltageCommand(amplitude=10.0, differential=1.0, bias=0.5, split_cycle=0.1), 0.0),
                    (VoltageCommand(amplitude=17.5, differential=-2.0, bias=3.0, split_cycle=-0.12), 0.0123),
                    (VoltageCommand(amplitude=9.0, differential=0.3, split_cycle=0.04, common_split=-0.08), 0.002),
                    (VoltageCommand(amplitude=9.0, split_cycle=0.1, common_split=0.12), 0.0)):  # (one sigma clipped)
        st[S["amplitude"]], st[S["differential"]], st[S["bias"]] = cmd.amplitude, cmd.differential, cmd.bias
        st[S["split_cycle"]], st[S["frequency"]], st[S["t0"]] = cmd.split_cycle, 34.0, t0
        st[S["common_split"]] = cmd.common_split
        ctrl = np.zeros(3)
        for t in np.linspace(t0, t0 + 2 / 34.0, 257):
            drive_step(st, ctrl, 2, 0, SUPPLY_V, t)
            assert (ctrl[2], ctrl[0]) == pytest.approx(waveform(cmd, t - t0), rel=1e-12, abs=1e-12)
            assert ctrl[1] == 0.0


def test_the_voltage_waveform_is_flappys():
    c = VoltageCommand(amplitude=10.0, differential=1.0, bias=0.5, split_cycle=0.1)
    T = 1 / 34.0
    left, right = waveform(c, 0.0)
    assert (left, right) == pytest.approx((11.5, 9.5))  # the peak at the cycle's start, on the bias
    # the left half-cycle lasts (1/2 - split) T, the right (1/2 + split) T: the troughs move accordingly
    assert waveform(c, 0.4 * T)[0] == pytest.approx(-11.0 + 0.5)
    assert waveform(c, 0.6 * T)[1] == pytest.approx(-9.0 + 0.5)
    assert waveform(VoltageCommand(amplitude=18.0, bias=3.5), 0.0)[0] == SUPPLY_V  # clipped to the supply
    drive = VoltageDrive(c)
    drive(2.5 * T)
    assert drive.phase == pytest.approx(2.5)


def _trough(cmd, side, n=20001):
    """Where (cycle fraction) one motor's voltage is least over a cycle: the end of its first half-cycle."""
    T = 1 / 34.0
    ts = np.linspace(0.0, T, n, endpoint=False)
    return float(ts[np.argmin([waveform(cmd, t)[side] for t in ts])] / T)


def test_the_common_split_lengthens_both_motors_first_half_cycle_within_flappys_range():
    """Both motors' first half-cycle lasts 1/2 + common split -/+ split cycle of the cycle (the troughs found by
    sampling the waveform), each kept within 0.35-0.65; the amplitude, bias and peak are unchanged."""
    from flapsim.hover.drive import SIGMA_RANGE

    assert SIGMA_RANGE == (0.35, 0.65)
    c = VoltageCommand(amplitude=10.0, bias=0.5, split_cycle=0.03, common_split=0.08)
    assert _trough(c, 0) == pytest.approx(0.5 + 0.08 - 0.03, abs=1e-4)
    assert _trough(c, 1) == pytest.approx(0.5 + 0.08 + 0.03, abs=1e-4)
    assert waveform(c, 0.0) == pytest.approx((10.5, 10.5))
    assert min(waveform(c, t)[0] for t in np.linspace(0, 1 / 34.0, 2001)) == pytest.approx(-9.5, abs=1e-4)
    clipped = VoltageCommand(amplitude=10.0, split_cycle=0.1, common_split=-0.12)
    assert _trough(clipped, 0) == pytest.approx(0.35, abs=1e-4)  # (1/2 - 0.12 - 0.1 = 0.28, kept at 0.35)
    assert _trough(clipped, 1) == pytest.approx(0.48, abs=1e-4)
    for bad in (0.2, float("nan")):
        with pytest.raises(ValueError, match="common_split"):
            VoltageCommand(common_split=bad)
    assert VoltageCommand.saturated(common_split=0.4).common_split == 0.15
    # the output stage saturates the split where both motors' half-cycles stay unclipped: +-(0.15 - |c|)
    sat = VoltageCommand(amplitude=10.0, common_split=-0.1).changed(split_cycle=0.12)
    assert sat.split_cycle == pytest.approx(0.05) and sat.input_range("split_cycle") == pytest.approx((-0.05, 0.05))
    assert _trough(sat, 0) == pytest.approx(0.5 - 0.1 - 0.05, abs=1e-4)  # (0.35: at the range's end, not past it)
    assert VoltageCommand().input_range("split_cycle") == (-0.15, 0.15)
    # a setting, not a control input: the controllers' changes carry it, the inputs' tuple leaves it out
    assert c.changed(amplitude=0.5).common_split == 0.08
    assert len(c.as_tuple()) == 4 and c.settings() == {"common_split": 0.08}


@pytest.fixture(scope="module")
def trimmed():
    return sim.trim_for("robot", AeroConfig())


def test_hover_trim_against_the_robots_published_figures(trimmed):
    """Hover voltage within 25 % of Flappy's thrust fit F_z = 0.0165 (V - 2.5115) N for the robot's weight, and the
    stroke amplitude at hover within 10 deg of the robot's about +-60 deg (Tu et al. 2019 / Fei et al. 2019)."""
    hb = Hummingbird("robot")
    fit_v = hb.weight / 0.0165 + 2.5115
    assert trimmed.command.amplitude == pytest.approx(fit_v, rel=0.25), (trimmed.command, fit_v)
    hb.reset(trimmed.command, rpy=(0.0, trimmed.body_pitch, 0.0))
    hb.hold(8, 34.0)
    th, beta = [], []
    adr = int(hb.model.joint("stroke_left").qposadr[0]), int(hb.model.joint("pitch_left").qposadr[0])
    q = hb.data.qpos[:7].copy()
    for _ in range(int(round(2 / 34.0 / hb.model.opt.timestep))):
        hb.step()
        hb.data.qpos[:7], hb.data.qvel[:6] = q, 0.0
        th.append(hb.data.qpos[adr[0]])
        beta.append(hb.data.qpos[adr[1]])
    amplitude_deg = math.degrees(0.5 * np.ptp(th))
    assert abs(amplitude_deg - 60.0) < 10.0, amplitude_deg
    # the free pitch hinge rests on its stops through the strokes, and the stiff stops hold it there
    swing = np.abs(np.array(beta) - math.pi / 2)
    assert 0.75 < swing.max() < 0.7854 + 0.06, swing.max()


def test_the_common_split_moves_the_held_robots_mean_force_fore_and_aft_and_keeps_its_symmetry(trimmed):
    """Body held at its trim, the nominal robot's mean wrench (aerodynamics and gravity) with the common split at
    -0.05, 0 and +0.05: the fore-aft force moves forwards with it, by 4-9 % of the weight each way (measured +0.062
    W from 0 to +0.05, +0.045 W from -0.05 to 0), and the mirror symmetry of the robot and of a waveform that is
    the same on both motors keeps the side force, roll and yaw moments where they were: the common split is a pitch trim alone."""
    from flapsim.hover import trim as trim_mod

    hb = Hummingbird("robot", engine="native")
    w = {c: trim_mod.mean_wrench(hb, dataclasses.replace(trimmed.command, common_split=c),
                                 body_pitch=trimmed.body_pitch, free=False) / trimmed.weight
         for c in (-0.05, 0.0, 0.05)}
    up, down = w[0.05][0] - w[0.0][0], w[0.0][0] - w[-0.05][0]
    assert 0.04 < up < 0.09 and 0.04 < down < 0.09, (up, down)
    for c in (-0.05, 0.05):  # side force, roll and yaw moments move by under 1e-4 of the fore-aft force's move
        moved = w[c] - w[0.0]  # (per weight; moments per weight, m: at c = 0 they are below 1e-6 of it already)
        assert np.all(np.abs(moved[[1, 3, 5]]) < 1e-4 * abs(moved[0])), (c, moved)


def test_held_at_its_trim_the_robots_wingbeats_repeat(trimmed):
    """The robot's timestep is a whole number of steps per wingbeat (robot.xml: 1/(34 x 294) s), so that its
    stepped simulation is periodic over a wingbeat: held at the trim pose, the per-wingbeat mean lift settles
    to a periodic motion (its change from one wingbeat to the next falls below 1e-7 of the lift by the 40th;
    measured 1e-9 by the 68th).  At 1e-4 s (294.12 steps a wingbeat) it kept wandering by 0.35 % (1.4 % peak to
    peak over wingbeats 11-68): the same check, run at that step, is the control that makes this one able to
    fail."""
    def lifts(timestep=None):
        hb = Hummingbird("robot", engine="native")
        m, d = hb.model, hb.data
        if timestep is not None:
            m.opt.timestep = timestep
        n = int(round(1 / (34.0 * m.opt.timestep)))
        hb.reset(trimmed.command, rpy=(0.0, trimmed.body_pitch, 0.0))
        hb.native.hold(d, hb._free_joint, qvel=np.zeros(6))  # (MuJoCo holds the body inside each step)
        wings = [w.body for w in hb.aero.wings]
        out = []
        for _ in range(40):
            total = 0.0
            for _ in range(n):
                hb.native.step(d)
                total += float(d.xfrc_applied[wings, 2].sum())
            out.append(total / n)
        return np.array(out)

    assert 1 / (34.0 * Hummingbird("robot").model.opt.timestep) == pytest.approx(294, abs=1e-9)
    lift = lifts()
    assert abs(lift[-1] - lift[-2]) < 1e-7 * abs(lift[-1]), np.diff(lift[-4:])
    lift_old = lifts(1e-4)
    assert np.std(lift_old[10:]) > 1e-3 * abs(np.mean(lift_old[10:]))


def test_randomised_robots_have_flappys_spread_and_each_seed_its_own():
    from flapsim.hover.vehicle import randomize_robot

    springs, mids, res, masses = [], [], [], []
    for seed in range(400):
        m = mujoco.MjModel.from_xml_path(ROBOT)
        d = randomize_robot(m, seed)
        springs.append(d["left"]["spring_factor"])
        mids.append(d["left"]["mid_stroke_rad"])
        res.append(d["left"]["resistance_factor"])
        masses.append(d["mass_factors"]["torso"])
    assert np.std(springs) == pytest.approx(0.07, rel=0.15) and np.mean(springs) == pytest.approx(1.0, abs=0.01)
    assert np.std(mids) == pytest.approx(0.05, rel=0.15)
    assert min(res) >= 1.0 and np.mean(res) == pytest.approx(1 + 0.1 * math.sqrt(2 / math.pi), abs=0.01)  # 1 + |N|
    assert np.std(masses) == pytest.approx(0.1, rel=0.15)
    a, b = Hummingbird("robot", randomize=7), Hummingbird("robot", randomize=7)
    assert a.drawn == b.drawn and a.mass == b.mass
    c = Hummingbird("robot", randomize=8)
    assert c.mass != a.mass
    assert c.mass == pytest.approx(float(np.sum(c.model.body_mass)), rel=1e-12)  # the subtree mass follows
    act = c.model.actuator("motor_left").id
    r = c.drawn["left"]["resistance_factor"]
    assert c.model.actuator_gainprm[act, 0] == pytest.approx(N * ETA * K_T / (R_OHM * r), rel=1e-4)
    with pytest.raises(ValueError, match="draws robots"):
        Hummingbird("actuated", randomize=1)


def test_a_randomised_robots_trim_nulls_its_roll_moment_with_the_differential():
    """Its two sides differ (spring, mid-stroke, stops, resistance): at zero differential its roll moment is
    not zero, and the trim solves for the differential that nulls it (to the trim's moment tolerance)."""
    from flapsim.hover import trim
    from flapsim.hover.vehicle import Hummingbird

    hb = Hummingbird("robot", randomize=7)
    tr = trim.solve(hb)
    tol = trim.trim_tolerance(hb) * hb.weight * 0.01  # N m, as the trim's moment residuals
    assert abs(tr.residual[3]) < tol and abs(tr.residual[4]) < tol
    assert abs(tr.command.differential) > 0.1  # V: it took a differential
    at_zero = trim.mean_wrench(hb, dataclasses.replace(tr.command, differential=0.0), body_pitch=tr.body_pitch)
    assert abs(at_zero[3]) > 10 * tol  # without it, the roll moment is far outside the tolerance
