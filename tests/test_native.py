"""The native step (flapsim.coupling.native): MuJoCo steps the aerodynamics and the robot's drive itself.

Each test compares against something independent of the native code: the Python step (the reference
coupling, stepped one mj_step at a time from Python), a sequential run, or a fresh run.
"""

import concurrent.futures

import mujoco
import numpy as np
import pytest

from flapsim.coupling import native
from flapsim.coupling.session import SimulationDivergedError
from flapsim.hover.drive import VoltageCommand
from flapsim.hover.vehicle import KEYFRAME, Hummingbird

pytestmark = pytest.mark.skipif(not native.available(), reason="the native step cannot run here")

CMD = VoltageCommand(amplitude=8.8, bias=0.03)


@pytest.fixture(scope="module")
def robot():
    hb = Hummingbird("robot", backend="compiled")
    m = native.compile_model(mujoco.MjSpec.from_file(str(hb.model_file)))
    return hb.model_file, m, native.NativeAerodynamics(m)


def _start(m, na, cmd=CMD, z=0.3):
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(KEYFRAME).id)
    d.qpos[:3] = (0.0, 0.0, z)
    na.command(d, cmd, t0=0.0)
    mujoco.mj_forward(m, d)
    return d


def _python_run(n, integrator=None, cmd=CMD):
    hb = Hummingbird("robot", backend="compiled")
    if integrator is not None:
        hb.model.opt.integrator = integrator
    hb.reset(cmd, position=(0.0, 0.0, 0.3))
    for _ in range(n):
        hb.drive()
        hb.aero.apply(hb.data)
        mujoco.mj_step(hb.model, hb.data)
    return hb


@pytest.mark.parametrize("integrator", [mujoco.mjtIntegrator.mjINT_EULER, mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                                        mujoco.mjtIntegrator.mjINT_RK4])
def test_native_step_equals_the_python_step_over_ten_strokes(robot, integrator):
    _, m, na = robot
    n = 1500  # 5 wingbeats = 10 strokes at 34 Hz and 0.1 ms
    ref = _python_run(n, integrator)
    saved = m.opt.integrator
    m.opt.integrator = integrator
    try:
        d = _start(m, na)
        na.step(d, n)
    finally:
        m.opt.integrator = saved
    assert d.time == pytest.approx(ref.data.time, abs=1e-12)
    assert np.max(np.abs(d.qpos - ref.data.qpos)) <= 1e-11
    assert np.max(np.abs(d.qvel - ref.data.qvel)) <= 1e-11 * max(1.0, np.max(np.abs(ref.data.qvel)))
    assert np.max(np.abs(d.xfrc_applied - ref.data.xfrc_applied)) <= 1e-11
    assert np.max(np.abs(ref.data.xfrc_applied)) > 1e-3  # the wings carry load
    # the wake advanced once per accepted step (RK4 calls the plugin four times a step)
    assert na.state(d)[native.S["steps"]] == n
    assert int(ref.aero.steps) == n


def test_extra_forward_calls_change_nothing(robot):
    _, m, na = robot
    a, b = _start(m, na), _start(m, na)
    for i in range(600):
        mujoco.mj_step(m, a)
        mujoco.mj_step(m, b)
        if i % 3 == 0:
            mujoco.mj_forward(m, b)
            mujoco.mj_forward(m, b)
    assert np.array_equal(a.qpos, b.qpos) and np.array_equal(a.qvel, b.qvel)
    assert np.array_equal(na.state(a), na.state(b))


def test_reset_data_restarts_the_wake(robot):
    _, m, na = robot
    fresh = _start(m, na)
    na.step(fresh, 800)
    d = _start(m, na)
    na.step(d, 500)
    mujoco.mj_resetData(m, d)  # zeroes the native state: no drive until commanded again
    assert not np.any(na.state(d)[:native.NS])
    mujoco.mj_resetDataKeyframe(m, d, m.key(KEYFRAME).id)
    d.qpos[:3] = (0.0, 0.0, 0.3)
    na.command(d, CMD, t0=0.0)
    mujoco.mj_forward(m, d)
    na.step(d, 800)
    assert np.array_equal(d.qpos, fresh.qpos)
    assert np.array_equal(na.state(d), na.state(fresh))


def test_copy_data_and_get_set_state_carry_the_wake(robot):
    _, m, na = robot
    d = _start(m, na)
    na.step(d, 700)
    c = mujoco.MjData(m)
    mujoco.mj_copyData(c, m, d)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    s = np.zeros(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s, spec)
    e = mujoco.MjData(m)
    mujoco.mj_setState(m, e, s, spec)
    mujoco.mj_forward(m, e)
    na.step(d, 400)
    na.step(c, 400)
    na.step(e, 400)
    for other in (c, e):
        assert np.array_equal(other.qpos, d.qpos)
        assert np.array_equal(na.state(other), na.state(d))


def test_many_data_of_one_model_in_threads_equal_sequential_runs(robot):
    _, m, na = robot
    cmds = [CMD, CMD.changed(differential=0.4), CMD.changed(bias=-0.5), CMD.changed(amplitude=9.5)]
    seq = []
    for cmd in cmds:
        d = _start(m, na, cmd)
        na.step(d, 600)
        seq.append(d.qpos.copy())
    ds = [_start(m, na, cmd) for cmd in cmds]
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda d: mujoco.mj_step(m, d, nstep=600), ds))
    for d, q in zip(ds, seq):
        assert np.array_equal(d.qpos, q)
    assert not np.array_equal(seq[0], seq[1])  # the commands differ, and so do the flights


def test_mujoco_rollout_in_threads_equals_sequential(robot):
    _, m, na = robot
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    starts = []
    for cmd in (CMD, CMD.changed(differential=0.5)):
        d = _start(m, na, cmd)
        na.step(d, 300)  # a wake to carry
        s = np.zeros(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, s, spec)
        starts.append(s)
    from mujoco import rollout

    state, _ = rollout.rollout(m, [mujoco.MjData(m), mujoco.MjData(m)], np.array(starts), nstep=4)
    for k, s in enumerate(starts):
        d = mujoco.MjData(m)
        mujoco.mj_setState(m, d, s, spec)
        for j in range(4):
            mujoco.mj_step(m, d)
            got = np.zeros(mujoco.mj_stateSize(m, spec))
            mujoco.mj_getState(m, d, got, spec)
            assert np.array_equal(state[k, j], got)


def test_a_diverging_native_run_is_a_named_error(robot):
    _, m, na = robot
    saved = m.opt.timestep
    m.opt.timestep = 5e-3  # 6 steps a wingbeat: MuJoCo auto-resets the diverged simulation
    try:
        d = _start(m, na)
        with pytest.raises(SimulationDivergedError, match="diverged"):
            for _ in range(40):
                na.step(d, 10)
    finally:
        m.opt.timestep = saved


def test_an_unbound_or_foreign_model_is_refused(robot):
    model_file, _, _ = robot
    plain = mujoco.MjModel.from_xml_path(str(model_file))
    with pytest.raises(ValueError, match="compile_model"):
        native.NativeAerodynamics(plain)


def test_a_numeric_of_another_layout_version_applies_nothing_and_check_says_so():
    """A saved model whose flapsim.native numeric another version wrote (its state laid out otherwise) must not be
    stepped through this version's raw views: nothing applied, and check() names it."""
    hb = Hummingbird("robot", backend="compiled")
    m = native.compile_model(mujoco.MjSpec.from_file(str(hb.model_file)))
    na = native.NativeAerodynamics(m)
    d = _start(m, na)
    na.step(d, 20)
    adr = int(m.numeric_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, native.NUMERIC)])
    m.numeric_data[adr + native.C["version"]] = native.VERSION - 1.0
    steps, ctrl = na.state(d)[native.S["steps"]], d.ctrl.copy()
    mujoco.mj_step(m, d, nstep=5)
    assert na.state(d)[native.S["steps"]] == steps and np.array_equal(d.ctrl, ctrl)  # no step, no drive
    with pytest.raises(RuntimeError, match="another flapsim version"):
        na.check(d)


def test_a_state_changed_after_the_forward_that_fixed_its_loads_is_an_error(robot):
    _, m, na = robot
    d = _start(m, na)
    na.step(d, 200)
    mujoco.mj_forward(m, d)  # computes this step's loads
    d.qvel[:3] += (0.0, 0.3, 0.0)  # then the state changes: those loads would be stale
    mujoco.mj_step(m, d)
    with pytest.raises(RuntimeError, match="changed after the mj_forward"):
        na.check(d)


def test_the_first_step_is_recomputed_exactly_after_a_state_change(robot):
    _, m, na = robot
    a = _start(m, na)  # _start ends with mj_forward: the first step's loads are computed from the start pose
    a.qvel[:3] = (0.1, 0.0, 0.0)  # changed before the first step: the first step is computed again
    na.step(a, 300)
    b = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, b, m.key(KEYFRAME).id)
    b.qpos[:3] = (0.0, 0.0, 0.3)
    b.qvel[:3] = (0.1, 0.0, 0.0)
    na.command(b, CMD, t0=0.0)
    na.step(b, 300)  # no forward before the change
    assert np.array_equal(a.qpos, b.qpos)


def test_the_vehicles_smaller_shedding_buffer_gives_the_same_flight():
    from flapsim.aero import AeroConfig

    big = Hummingbird("robot", config=AeroConfig(shedding_buffer=2048))
    small = Hummingbird("robot")  # the vehicle's default: Hummingbird.SHEDDING_BUFFER
    assert small.native.nstate < big.native.nstate / 2
    for hb in (big, small):
        hb.reset(CMD, position=(0.0, 0.0, 0.3))
        hb.fly(1500)  # 10 strokes
    assert np.array_equal(big.data.qpos, small.data.qpos)


def test_the_native_hold_and_release_fly_as_the_python_ones():
    out = []
    for engine in ("python", "native"):
        hb = Hummingbird("robot", engine=engine)
        hb.reset(CMD, position=(0.0, 0.0, 0.3), velocity=(0.05, 0.0, 0.0))
        hb.hold(3, CMD.frequency, velocity=np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0]))
        held = hb.data.qpos[:7].copy()
        hb.release(velocity=(0.05, 0.0, 0.0))
        hb.fly(600)
        out.append((held, hb.data.qpos.copy(), hb.data.qvel.copy()))
    (h0, q0, v0), (h1, q1, v1) = out
    assert np.array_equal(h0, h1) and np.array_equal(q0, q1) and np.array_equal(v0, v1)
    assert h0[2] == 0.3  # held where it started


def test_a_timestep_changed_after_binding_is_flown_as_the_python_step_flies_it(robot):
    _, m, na = robot
    saved = m.opt.timestep
    m.opt.timestep = 5e-5  # the viewer lets a user do this
    try:
        d = _start(m, na)
        na.step(d, 1200)
    finally:
        m.opt.timestep = saved
    hb = Hummingbird("robot", backend="compiled", engine="python")
    hb.model.opt.timestep = 5e-5
    hb.reset(CMD, position=(0.0, 0.0, 0.3))
    for _ in range(1200):
        hb.drive()
        hb.aero.apply(hb.data)
        mujoco.mj_step(hb.model, hb.data)
    assert d.time == pytest.approx(hb.data.time, abs=1e-12)
    assert np.max(np.abs(d.qpos - hb.data.qpos)) <= 1e-11


def test_the_callbacks_load_from_the_disk_cache_and_a_moved_struct_gets_its_own():
    """MuJoCo's callbacks are cached closures over the struct offsets (native._build): built again with the
    same offsets they load from numba's disk cache; with one offset moved (a MuJoCo build whose mjData differs)
    their cache key differs, so numba never serves them a callback compiled for the other layout."""
    native.register()
    again = native._build()
    assert all(f.cache_hits == 1 for f in again.values()), {k: f.cache_hits for k, f in again.items()}
    real = native._offsets_tuple()
    moved = real[:native.O_TIME] + (real[native.O_TIME] + 8,) + real[native.O_TIME + 1:]
    orig = native._offsets_tuple
    try:
        native._offsets_tuple = lambda: moved
        fresh = native._build()  # (compiled once, about 8 s; cached under its own key afterwards)
    finally:
        native._offsets_tuple = orig

    def key(f):  # numba's cache index key: the signature, the target, hashes of the bytecode and the cells
        return f._cache._index_key(f._sig, f._targetdescr.target_context.codegen())

    for name in ("nstate", "reset", "compute", "advance"):
        assert fresh[name].__wrapped__.__closure__[0].cell_contents == moved
        assert key(fresh[name]) != key(again[name]), name
    assert key(fresh["init"]) == key(again["init"])  # (no cells: the same callback for any layout)
