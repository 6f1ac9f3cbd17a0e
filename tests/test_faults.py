"""Faults that once gave wrong numbers silently: each now ends in a named error or in the correct result.

Items 1-4 of the "no silent wrong results" issue, each compared against a run alone with the same physics.
"""

import mujoco
import numpy as np
import pytest

from flapsim import robofly
from flapsim.cli import main
from flapsim.coupling import Aerodynamics, SimulationDivergedError
from flapsim.paths import model_path

ROBOFLY = str(model_path("robofly/robofly.xml"))


def _robofly(timestep=None):
    m = mujoco.MjModel.from_xml_path(ROBOFLY)
    if timestep is not None:
        m.opt.timestep = timestep
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
    return m, d


def _fly(aero, m, d, n, drive=None, extra_forward=False):
    """n steps with the servos on the Robofly pattern; the wing's z force per step."""
    drive = drive or robofly.servos(m)
    pat = robofly.pattern()
    out = np.empty(n)
    for i in range(n):
        drive.apply(d, pat(d.time))
        aero.step(d)
        if extra_forward:
            mujoco.mj_forward(m, d)
        out[i] = d.xfrc_applied[m.body("wing").id, 2]
    return out


# -- 1. a diverging run -------------------------------------------------------------------------------------
def test_muJoCos_auto_reset_is_an_error_not_a_user_reset():
    m, d = _robofly(timestep=0.1)
    aero = Aerodynamics(m)
    with pytest.raises(SimulationDivergedError, match="bad acceleration"):
        _fly(aero, m, d, 400)
    assert d.time < 400 * 0.1  # it did restart (MuJoCo's reset), and flapsim stopped at the first


def test_a_user_reset_still_resets_the_wake():
    m, d = _robofly()
    aero = Aerodynamics(m)
    a = _fly(aero, m, d, 300)
    mujoco.mj_resetDataKeyframe(m, d, m.key("start").id)
    b = _fly(aero, m, d, 300)
    np.testing.assert_array_equal(a, b)


@pytest.mark.filterwarnings("ignore:flapsim.*steps per wingbeat:RuntimeWarning")  # the run is diverging anyway
@pytest.mark.parametrize("timestep", ["0.1", "0.05"])
def test_robofly_cli_exits_non_zero_on_divergence_and_prints_no_figures(timestep, tmp_path, capsys):
    assert main(["robofly", "--timestep", timestep, "--cycles", "4", "--out", str(tmp_path)]) == 1
    cap = capsys.readouterr()
    assert "DivergedError" in cap.err and "lift N" not in cap.out


# -- 2. one model, two MjData ---------------------------------------------------------------------------------
def test_one_binding_refuses_a_second_mjdata():
    m, d1 = _robofly()
    d2 = mujoco.MjData(m)
    aero = Aerodynamics(m)
    aero.step(d1)
    with pytest.raises(RuntimeError, match="one Aerodynamics per MjData"):
        aero.step(d2)


def test_two_bindings_of_one_model_fly_two_mjdata_as_if_alone():
    alone_m, alone_d = _robofly()
    alone = _fly(Aerodynamics(alone_m), alone_m, alone_d, 400)
    m, d1 = _robofly()
    d2 = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d2, m.key("start").id)
    a1 = Aerodynamics(m)
    a2 = Aerodynamics(m)  # formerly: "fluid density is 0" (the first binding had zeroed it)
    assert a2.rho == a1.rho == 880.0
    np.testing.assert_array_equal(m.dof_armature, alone_m.dof_armature)  # the stabiliser's armature once
    m.opt.density = 880.0  # the user restores the density: a third binding adds no armature either
    Aerodynamics(m)
    np.testing.assert_array_equal(m.dof_armature, alone_m.dof_armature)
    assert m.opt.density == 0.0
    drive = robofly.servos(m)
    pat = robofly.pattern()
    f1, f2 = np.empty(400), np.empty(400)
    body = m.body("wing").id
    for i in range(400):  # interleaved, step by step
        for a, d, f in ((a1, d1, f1), (a2, d2, f2)):
            drive.apply(d, pat(d.time))
            a.step(d)
            f[i] = d.xfrc_applied[body, 2]
    np.testing.assert_array_equal(f1, alone)
    np.testing.assert_array_equal(f2, alone)


# -- 3. an extra mj_forward ---------------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["EULER", "IMPLICITFAST"])
def test_an_extra_mj_forward_after_each_step_changes_nothing(integrator):
    runs = []
    for extra in (False, True):
        m, d = _robofly()
        m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator}")
        runs.append((_fly(Aerodynamics(m), m, d, 600, extra_forward=extra), d.qpos.copy()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


# -- 4. integrator or timestep changed after binding ---------------------------------------------------------
def test_a_timestep_changed_after_binding_is_what_a_fresh_binding_gives():
    m, d = _robofly()
    aero = Aerodynamics(m)  # bound at 6 ms
    m.opt.timestep = 0.003
    changed = _fly(aero, m, d, 500)
    fresh_m, fresh_d = _robofly(timestep=0.003)
    fresh = _fly(Aerodynamics(fresh_m), fresh_m, fresh_d, 500)
    np.testing.assert_allclose(changed, fresh, rtol=0, atol=1e-12 * np.abs(fresh).max())
    assert aero.wings[0].state.steps == 500


def test_rk4_switched_on_after_binding_advances_the_wake_once_per_step():
    m, d = _robofly()
    aero = Aerodynamics(m)
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    with aero.installed(d):
        drive, pat = robofly.servos(m), robofly.pattern()
        for _ in range(200):
            drive.apply(d, pat(d.time))
            mujoco.mj_step(m, d)
    assert aero.wings[0].state.steps == 200
