"""The MuJoCo coupling: same forces as the core, once per step, reset, callbacks, bad models."""

import math
import warnings

import mujoco
import numpy as np
import pytest

from flapsim import AeroConfig, StripKinematics, WingAero
from flapsim.coupling import Aerodynamics, DeclarationError, DmControlHook, NonFiniteForceError
from flapsim.paths import model_path
from flapsim.robofly import pattern

XML = model_path("robofly/robofly.xml").read_text()
PAT = pattern("advanced")


def load(xml=XML, integrator=None, timestep=None):
    m = mujoco.MjModel.from_xml_string(xml)
    if integrator is not None:
        m.opt.integrator = integrator
    if timestep is not None:
        m.opt.timestep = timestep
    return m


def set_pose(m, d, t):
    """Drive the joints kinematically: the pattern's angles and rates, exactly."""
    q = PAT(t)
    d.time = t
    for i, key in enumerate(("theta", "psi", "beta")):
        d.qpos[i], d.qvel[i] = q[key][0], q[key][1]
    return q


def test_coupling_equals_the_core_on_the_same_kinematics():
    """Prescribed joint motion in MuJoCo against the core fed with the same angles (eqs. 119-122).

    Accelerations: both sides take the backward difference of u_N and beta_dot
    over the step, so every component must agree to round-off.
    """
    m = load()
    aero = Aerodynamics(m, stabilise_added_mass=False)
    d = mujoco.MjData(m)
    wing = aero.wings[0].decl.wing
    core = WingAero(wing, rho=880.0)
    st = core.initial_state()
    h = m.opt.timestep
    prev = None
    for i in range(2500):
        t = i * h
        q = set_pose(m, d, t)
        aero.apply(d)
        kin = StripKinematics.from_angles(wing, theta=q["theta"][0], theta_dot=q["theta"][1], theta_ddot=0.0,
                                          beta=q["beta"][0], beta_dot=q["beta"][1], beta_ddot=0.0)
        if prev is None:
            u_N_dot = np.zeros(wing.n_strips)
            beta_ddot = np.zeros(wing.n_strips)
        else:
            u_N_dot = (kin.u_N - prev.u_N) / h
            beta_ddot = (kin.beta_dot - prev.beta_dot) / h
        kin = StripKinematics(**{**kin.__dict__, "u_N_dot": u_N_dot, "beta_ddot": beta_ddot})
        prev = kin
        ref = core.step(st, kin, h if i else 0.0)
        got = aero.wings[0].out.loads
        scale = np.abs(ref.array).max() + 1e-12
        np.testing.assert_allclose(got.array, ref.array, rtol=0, atol=1e-9 * scale)
        assert got.reversal == ref.reversal and got.stroke == ref.stroke
    assert st.strokes >= 4  # the secondary wakes are in play
    # the wrench: total force along the wing's normal and chord, world frame
    ws = aero.wing("robofly")
    F_N, F_P, _ = ref._total
    np.testing.assert_allclose(ws.force, F_N.sum() * ws.normal - F_P.sum() * ws.chord, rtol=1e-12)


def _strip_wrench_reference(ws, xipos):
    """Plain loop: sum over strips of r x F plus the hinge moments."""
    F_N, F_P, M = ws.loads._total
    torque = np.zeros(3)
    force = np.zeros(3)
    for i in range(F_N.size):
        f = F_N[i] * ws.normal - F_P[i] * ws.chord
        force += f
        torque += np.cross(ws.strip_points[i] - xipos, f) - M[i] * ws.span
    return force, torque


def _applied_at(times):
    """Robofly's wing posed (set_pose) and its loads applied at each of ``times``: yields (model, data, aero)."""
    m = load()
    aero = Aerodynamics(m)
    d = mujoco.MjData(m)
    for t in times:
        set_pose(m, d, t)
        aero.apply(d)
        yield m, d, aero


def test_component_forces_from_the_step_arrays_are_the_loads_components_and_sum_to_the_force():
    """WingState.component_forces reads the last step's arrays as they are (Robofly's per-step traces); each
    row must be that component's force from the copied WingLoads, and the rows must add up to the force."""
    for m, d, aero in _applied_at((0.7, 2.1, 3.3)):
        ws = aero.wing("robofly")
        fast = ws.component_forces()
        arr = ws.loads.array
        slow = [arr[k, 0].sum() * ws.normal - arr[k, 1].sum() * ws.chord for k in range(arr.shape[0])]
        np.testing.assert_allclose(fast, slow, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(fast.sum(axis=0), ws.force, rtol=1e-12, atol=1e-12)


def test_compiled_lift_and_drag_are_the_component_forces_projected():
    """WingState.lift_and_drag_into (one compiled call per step of Robofly's loop) against the plain projection of
    component_forces and of the force on the stroke plane's up and stroke direction, both signs."""
    for m, d, aero in _applied_at((0.7, 2.1, 3.3)):
        ws = aero.wing("robofly")
        up, H = ws.up, ws.stroke_dir
        for sign in (1.0, -1.0):
            lift, drag, by = np.zeros(3), np.zeros(3), np.zeros((2, 6, 3))
            ws.lift_and_drag_into(1, sign, lift, drag, by)
            vec = ws.component_forces()
            np.testing.assert_allclose(by[:, :, 1], [vec @ up, -(vec @ H) * sign], rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose([lift[1], drag[1]], [ws.force @ up, -(ws.force @ H) * sign], rtol=1e-13,
                                       atol=1e-15)
            assert not lift[[0, 2]].any() and not by[:, :, [0, 2]].any()  # only step 1 written


def test_lift_and_drag_without_numba_loaded_are_the_same(monkeypatch):
    """lift_and_drag_into's numpy branch (a reference session in a process that has not imported numba) against
    its compiled one."""
    from flapsim.coupling import session

    for m, d, aero in _applied_at((0.7, 3.3)):
        ws = aero.wing("robofly")
        fast, plain = [np.zeros(2) for _ in range(2)], [np.zeros(2) for _ in range(2)]
        by_fast, by_plain = np.zeros((2, 6, 2)), np.zeros((2, 6, 2))
        ws.lift_and_drag_into(1, -1.0, *fast, by_fast)
        with monkeypatch.context() as mp:
            mp.setattr(session, "fastpath", None)
            ws.lift_and_drag_into(1, -1.0, *plain, by_plain)
        np.testing.assert_allclose(np.concatenate([*plain, by_plain.ravel()]),
                                   np.concatenate([*fast, by_fast.ravel()]), rtol=1e-12, atol=1e-15)


def test_wrench_is_moved_to_the_centre_of_mass():
    for m, d, aero in _applied_at((0.7, 2.1, 3.3)):
        pass
    ws = aero.wing("robofly")
    b = m.body("wing").id
    force, torque = _strip_wrench_reference(ws, d.xipos[b])
    F_N, F_P, _ = ws.loads._total
    np.testing.assert_allclose(ws.strip_forces(), [F_N[i] * ws.normal - F_P[i] * ws.chord for i in range(F_N.size)],
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d.xfrc_applied[b, :3], force, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(d.xfrc_applied[b, 3:], torque, rtol=1e-10, atol=1e-14)


def _fly(m, steps, *, mode, extra_forward=False, wind=None):
    aero = Aerodynamics(m, wind=wind)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
    servos = [(m.actuator(f"{j}_p").id, m.actuator(f"{j}_v").id, m.actuator(f"{j}_a").id, k)
              for j, k in (("stroke", "theta"), ("deviation", "psi"), ("pitch", "beta"))]
    qs = []

    def drive():
        q = PAT(d.time)
        for p, v, a, k in servos:
            d.ctrl[p], d.ctrl[v], d.ctrl[a] = q[k]

    if mode == "callback":
        with aero.installed(d):
            for _ in range(steps):
                drive()
                mujoco.mj_step(m, d)
                if extra_forward:
                    mujoco.mj_forward(m, d)
                    mujoco.mj_forward(m, d)
                qs.append(d.qpos.copy())
    else:
        for _ in range(steps):
            drive()
            if extra_forward:
                aero.apply(d)
                aero.apply(d)
            aero.step(d)
            qs.append(d.qpos.copy())
    return aero, np.array(qs)


@pytest.mark.parametrize("integrator", ["mjINT_EULER", "mjINT_IMPLICIT", "mjINT_IMPLICITFAST", "mjINT_RK4"])
def test_state_advances_once_per_step_under_every_integrator(integrator):
    m_a = load(integrator=getattr(mujoco.mjtIntegrator, integrator))
    m_b = load(integrator=getattr(mujoco.mjtIntegrator, integrator))
    m_c = load(integrator=getattr(mujoco.mjtIntegrator, integrator))
    n = 400
    a, qa = _fly(m_a, n, mode="callback")
    b, qb = _fly(m_b, n, mode="callback", extra_forward=True)
    c, qc = _fly(m_c, n, mode="explicit", extra_forward=True)
    assert a.steps == c.steps == n
    assert b.steps == n + 1  # its mj_forward after the last step already starts step n + 1
    assert a.wings[0].state.steps == n
    np.testing.assert_array_equal(qa, qb)  # extra mj_forward calls change nothing
    np.testing.assert_array_equal(qa, qc)  # the explicit step is the same mechanism
    assert a.wings[0].state == c.wings[0].state


def test_reset_or_a_jump_back_in_time_resets_the_state():
    m = load()
    aero = Aerodynamics(m)
    d = mujoco.MjData(m)
    forces = []
    for _ in range(2):
        mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
        run = []
        for _ in range(300):
            q = PAT(d.time)
            d.ctrl[:] = [q["theta"][0], q["theta"][1], q["theta"][2], 0, 0, 0, q["beta"][0], q["beta"][1], q["beta"][2]]
            aero.step(d)
            run.append(d.xfrc_applied[m.body("wing").id].copy())
        forces.append(np.array(run))
        assert aero.wings[0].state.steps == 300
    np.testing.assert_array_equal(forces[0], forces[1])


def test_callback_does_not_break_compilation():
    m = load()
    d = mujoco.MjData(m)
    aero = Aerodynamics(m)
    with aero.installed(d):
        other = mujoco.MjModel.from_xml_string(XML)  # compiles while the callback is installed
        spec = mujoco.MjSpec.from_string(XML)
        spec.compile()
        from dm_control import mujoco as dm_mujoco

        physics = dm_mujoco.Physics.from_xml_string(XML)
        physics.step()
        mujoco.mj_step(m, d)
    assert other.nbody == m.nbody
    assert aero.steps == 1
    assert mujoco.get_mjcb_control() is None  # removed on exit


def test_dm_control_hook_matches_the_explicit_step_and_rebinds_after_recompiling():
    from dm_control import mujoco as dm_mujoco

    physics = dm_mujoco.Physics.from_xml_string(XML)
    hook = DmControlHook()
    m = load()
    aero = Aerodynamics(m)
    d = mujoco.MjData(m)
    physics.reset(keyframe_id=0)
    hook.initialize_episode(physics, None)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    for i in range(50):
        for data in (physics.data.ptr, d):
            q = PAT(data.time)
            data.ctrl[0:3] = q["theta"]
            data.ctrl[6:9] = q["beta"]
        hook.before_substep(physics, None)
        physics.step()
        aero.step(d)
    np.testing.assert_allclose(physics.data.qpos, d.qpos, rtol=1e-12, atol=1e-14)
    assert physics.model.opt.density == 0.0  # MuJoCo's own fluid model is off
    first = hook.aero
    physics.reload_from_xml_string(XML)
    hook.before_substep(physics, None)
    assert hook.aero is not first and hook.aero.steps == 1


def test_wind_counts_like_the_wing_moving_through_still_air():
    """A fixed wing in a wind equals the same wing when the world moves: only relative velocity enters."""
    m = load()
    d = mujoco.MjData(m)
    set_pose(m, d, 1.3)
    d.qvel[:] = 0.0
    aero = Aerodynamics(m, wind=[0.0, 0.0, -0.3], config=AeroConfig())
    aero.apply(d)
    ws = aero.wing("robofly")
    u_N = ws.loads.components["quasi_steady"].F_N  # downward wind on a wing pitched at beta
    assert np.all(np.abs(u_N) > 0)
    expect_u_N = -0.3 * (ws.normal @ np.array([0.0, 0.0, 1.0]))
    # quasi-steady normal force with u_P from the wind only: 2 pi rho b u_P u_N (beta_dot = 0)
    b = aero.wings[0].decl.wing.b
    u_P = -0.3 * (ws.chord @ np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(u_N, 2 * math.pi * 880 * b * u_P * expect_u_N * aero.wings[0].decl.wing.dr, rtol=1e-10)


HUGE = XML.replace('density="880"', 'density="1e300"')  # with a fast wing every force overflows


def test_nonfinite_force_stops_with_the_wing_component_and_time():
    m = load(HUGE)
    aero = Aerodynamics(m)
    d = mujoco.MjData(m)
    set_pose(m, d, 0.5)
    d.qvel[0] = 1e9  # below MuJoCo's own limit (1e10), where it would reset the state
    with pytest.raises(NonFiniteForceError, match=r"wing 'robofly': the quasi_steady, .* non-finite at t = 0\.5 s"):
        aero.apply(d)
    assert np.all(np.isfinite(d.xfrc_applied))


def test_nonfinite_force_inside_the_callback_is_raised_when_the_block_ends():
    m = load(HUGE)
    aero = Aerodynamics(m)
    d = mujoco.MjData(m)
    set_pose(m, d, 0.5)
    d.qvel[0] = 1e9
    with pytest.raises(NonFiniteForceError, match="robofly"):
        with aero.installed(d):
            mujoco.mj_forward(m, d)
            assert np.all(np.isfinite(d.xfrc_applied))
            mujoco.mj_step(m, d)  # the forces stay off
            assert not np.any(d.xfrc_applied)
    assert mujoco.get_mjcb_control() is None


def test_coarse_timestep_warns():
    m = load(timestep=1 / 0.168 / 100)
    aero = Aerodynamics(m)
    d = mujoco.MjData(m)
    with pytest.warns(RuntimeWarning, match="steps per wingbeat"):
        for i in range(260):
            set_pose(m, d, i * m.opt.timestep)
            aero.apply(d)
    m = load(timestep=1 / 0.168 / 400)
    aero = Aerodynamics(m)
    d = mujoco.MjData(m)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for i in range(1000):
            set_pose(m, d, i * m.opt.timestep)
            aero.apply(d)


def test_added_mass_stabiliser_keeps_small_steps_stable():
    """Robofly in oil at 8000 steps per wingbeat diverged before the stabiliser (added inertia > joint's own)."""
    m = load(timestep=1 / 0.168 / 8000)
    aero, q = _fly(m, 3000, mode="explicit")
    assert np.all(np.isfinite(q)) and np.max(np.abs(q[:, 2])) < 3.0


DECL = ('<text name="flapsim.wing.robofly" data="body=wing; stroke=stroke; deviation=deviation; pitch=pitch;\n'
        '          planform=drosophila; R=0.25; r_inactive=0.06; strips=20; chord_axis=-1 0 0; span=0 1 0; up=0 0 1"/>')


@pytest.mark.parametrize(
    "edit, words",
    [
        (lambda x: x.replace(DECL, ""), "declares no wing"),
        (lambda x: x.replace("strips=20", "strip=20"), "unknown key 'strip'"),
        (lambda x: x.replace("planform=drosophila", "planform=dragonfly"), "unknown planform 'dragonfly'"),
        (lambda x: x.replace("body=wing;", "body=wings;"), "body='wings' names no body"),
        (lambda x: x.replace("pitch=pitch;", "pitch=pich;"), "pitch='pich' names no joint"),
        (lambda x: x.replace("R=0.25", "R=0.30"), "the planform reaches R = 0.3 m but the geoms of body 'wing'"),
        (lambda x: x.replace('density="880"', 'density="0"'), "fluid density is 0"),
        (lambda x: x.replace("strips=20", "strips=0"), "strips must be an integer"),
        (lambda x: x.replace("span=0 1 0", "span=1 0 0"), "perpendicular"),
        (lambda x: x.replace("R=0.25", "R=0.25; chord=0.1"), "does not take key"),
        (lambda x: x.replace('name="flapsim.wing.robofly"', 'name="flapsim_wing_robofly"'), "must be named"),
        (lambda x: x.replace("strips=20", "r_inactive=0.3"), "given twice"),
    ],
)
def test_bad_declarations_name_the_element(edit, words):
    xml = edit(XML)
    assert xml != XML
    m = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(DeclarationError, match=words):
        Aerodynamics(m)


def test_joint_off_the_wing_chain_is_rejected():
    xml = XML.replace("</worldbody>", '<body name="other" pos="1 0 0"><joint name="loose"/>'
                                      '<geom type="sphere" size="0.01"/></body></worldbody>')
    xml = xml.replace("deviation=deviation;", "deviation=loose;")
    with pytest.raises(DeclarationError, match="deviation joint 'loose' is not on the chain of body 'wing'"):
        Aerodynamics(mujoco.MjModel.from_xml_string(xml))


def test_the_model_loads_in_plain_mujoco_and_dm_control_and_steps_without_warnings():
    from dm_control import mjcf

    for name in ("robofly/robofly.xml", "robofly/scene.xml"):
        m = mujoco.MjModel.from_xml_path(str(model_path(name)))
        d = mujoco.MjData(m)
        for _ in range(100):
            mujoco.mj_step(m, d)
        assert not any(w.number for w in d.warning), name
        root = mjcf.from_path(str(model_path(name)))
        assert root.find("body", "wing") is not None
    m = mujoco.MjModel.from_xml_path(str(model_path("robofly/robofly.xml")))
    assert (m.nq, m.nv, m.nu, m.nbody) == (3, 3, 9, 5)
    masses = {m.body(i).name: float(m.body_mass[i]) for i in range(1, m.nbody)}
    assert masses["wing"] == pytest.approx(0.041) and masses["stroke_arm"] == pytest.approx(0.2)


def test_a_layout_reaching_outside_its_buffers_applies_nothing_and_says_so():
    """The compiled step reads its slots through raw pointers (no bounds check, no reference count): a layout whose
    last slot lies past the end of either buffer, or a buffer that is not contiguous float64s, must be refused
    before anything is read or written."""
    from flapsim.coupling import fastpath

    m = load()
    aero = Aerodynamics(m, stabilise_added_mass=False)
    d = mujoco.MjData(m)
    set_pose(m, d, 0.01)
    mujoco.mj_forward(m, d)
    arena = aero._arena
    before = arena.state.copy()
    args = (d.xpos, d.xmat, d.cvel, d.subtree_com, d.xipos, d.xfrc_applied, d.qacc, d.qfrc_applied,
            np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), False, np.zeros(3), 0.0, arena.constants)
    bits = fastpath.session_step(*args, arena.state, arena.layout, arena.status)
    assert bits & fastpath.BAD_LOADS == 0 and np.any(d.xfrc_applied != 0.0)  # the real layout: a wrench
    arena.state[:] = before
    short = arena.state[:-1].copy()  # one value short: the last slot (w_N) would end past the buffer
    bits = fastpath.session_step(*args, short, arena.layout, arena.status)
    assert bits & fastpath.BAD_LAYOUT and np.all(d.xfrc_applied == 0.0)
    assert np.array_equal(short, before[:-1])  # nothing of the state was touched
    d.xfrc_applied[:] = 1.0
    bits = fastpath.session_step(*args[:-1], arena.constants[:-1].copy(), arena.state, arena.layout, arena.status)
    wing = int(arena.layout[0, 6])  # the constants' last slot (e_ref): the wing's wrench zero, the rest untouched
    assert bits & fastpath.BAD_LAYOUT and not d.xfrc_applied[wing].any()
    assert np.all(np.delete(d.xfrc_applied, wing, axis=0) == 1.0)
    assert np.array_equal(arena.state, before)
    strided = np.repeat(arena.state, 2)[::2]  # the same values, 16-byte strides: raw views would misread them
    bits = fastpath.session_step(*args, strided, arena.layout, arena.status)
    assert bits & fastpath.BAD_LAYOUT and np.array_equal(strided, before)
