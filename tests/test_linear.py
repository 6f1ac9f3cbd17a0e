"""Linear hover models from full simulations, matrix functions, LQR: against independent references."""

import math

import numpy as np
import pytest

from flapsim.aero import AeroConfig
from flapsim.hover import linear
from flapsim.hover.sim import linear_for
from flapsim.hover.vehicle import Hummingbird

scipy_linalg = pytest.importorskip("scipy.linalg")


def test_expm_and_logm_match_scipy_and_invert_each_other():
    rng = np.random.default_rng(0)
    for scale in (0.05, 0.5, 3.0):
        M = rng.normal(0.0, scale, (7, 7))
        np.testing.assert_allclose(linear.expm(M), scipy_linalg.expm(M), rtol=1e-11, atol=1e-12)
        E = scipy_linalg.expm(M * 0.3)
        np.testing.assert_allclose(linear.logm(E), scipy_linalg.logm(E).real, rtol=1e-8, atol=1e-10)
    with pytest.raises(ValueError, match="negative real axis"):
        linear.logm(np.diag([1.0, -0.5]))


def test_lqr_matches_scipy_riccati():
    rng = np.random.default_rng(1)
    A = np.eye(5) + rng.normal(0, 0.1, (5, 5))
    B = rng.normal(0, 1.0, (5, 2))
    Q, R = np.diag(rng.uniform(0.5, 2, 5)), np.diag([1.0, 3.0])
    K, P = linear.lqr(A, B, Q, R)
    P_ref = scipy_linalg.solve_discrete_are(A, B, Q, R)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9)
    assert np.all(np.abs(np.linalg.eigvals(A - B @ K)) < 1)


@pytest.fixture(scope="module")
def model():
    return linear_for("actuated", AeroConfig())


def test_hover_model_is_symmetric_and_its_kinematic_rows_are_right(model):
    A, B = model.A, model.B
    lon = [linear.STATES.index(s) for s in linear.LONGITUDINAL]
    lat = [linear.STATES.index(s) for s in linear.LATERAL]
    # left-right symmetry: no coupling between the longitudinal and lateral motions
    assert np.max(np.abs(A[np.ix_(lon, lat)])) < 1e-6 * np.max(np.abs(A))
    assert np.max(np.abs(A[np.ix_(lat, lon)])) < 1e-6 * np.max(np.abs(A))
    u_lon = [0, 2, 4, 5]  # amplitude, bias, frequency, pitch amplitude
    u_lat = [1, 3]  # differential, split cycle
    assert np.max(np.abs(B[np.ix_(lon, u_lat)])) < 1e-6 * np.max(np.abs(B))
    assert np.max(np.abs(B[np.ix_(lat, u_lon)])) < 1e-6 * np.max(np.abs(B))
    # position is the integral of velocity (the cycle average of the same thing)
    for p, v in (("x", "vx"), ("y", "vy"), ("z", "vz")):
        assert A[linear.STATES.index(p), linear.STATES.index(v)] == pytest.approx(1.0, abs=0.03)
    # nothing depends on where the vehicle is (no ground effect, uniform air): zero position columns
    assert np.max(np.abs(A[:, :3])) < 1e-6 * np.max(np.abs(A))
    # tilting the mean thrust (= weight) by a small pitch angle accelerates at ~g per rad
    assert A[linear.STATES.index("vx"), linear.STATES.index("pitch")] == pytest.approx(9.81, rel=0.06)
    assert A[linear.STATES.index("vy"), linear.STATES.index("roll")] == pytest.approx(-9.81, rel=0.06)


def test_thrust_derivative_matches_the_trims_held_body_measurement(model):
    tr = model.trim
    dFz_dA = tr.derivatives[0, 0]  # N/rad, body held (trim.solve)
    mass = Hummingbird("actuated").mass
    # the trim measures it with the body held, the model in free flight (the body recoils under the wings and
    # starts to climb within the window): measured 14 % apart with the wake settled, 5 % after one wingbeat
    assert model.B[linear.STATES.index("vz"), 0] == pytest.approx(dFz_dA / mass, rel=0.2)


def test_linear_model_predicts_the_full_simulation_over_six_wingbeats(model):
    tr = model.trim
    v = Hummingbird("actuated")
    T = 6 / tr.command.frequency
    for j, amp, watch in ((linear.STATES.index("roll"), 0.02, ("y", "vy", "roll", "p")),
                          (linear.STATES.index("vx"), 0.05, ("x", "vx"))):
        dx = np.zeros(12)
        dx[j] = amp
        x0, xT = linear._fly(v, tr, tr.command, dx, 6, 1)
        r0, rT = linear._fly(v, tr, tr.command, np.zeros(12), 6, 1)
        pred = linear.expm(model.A * T) @ (x0 - r0)
        for name in watch:
            k = linear.STATES.index(name)
            assert (xT - rT)[k] == pytest.approx(pred[k], rel=0.2), name


def test_modes_are_those_of_insect_hover_qualitatively(model):
    lon = model.modes(linear.LONGITUDINAL)
    kinds = [m.kind for m in lon]
    # Sun & Xiong 2005 (J. Exp. Biol. 208:447): an unstable oscillatory longitudinal mode and two subsidence modes (and neutral position)
    assert kinds.count("unstable oscillatory") == 1
    assert kinds.count("subsidence") == 2
    osc = next(m for m in lon if m.kind == "unstable oscillatory")
    assert {"x", "vx"} & set(osc.states)
    text = model.report()
    assert "longitudinal" in text and "lateral" in text and "Sun & Xiong" in text


def test_lqr_controller_stabilises_the_linear_model_and_rejects_bad_weights(model):
    for d in (0, 1, 3):
        c = linear.LQRHover(model, linear.LQRWeights(delay_steps=d))
        assert np.all(c.closed_loop_eigenvalues.real < 0), d
        assert c.K.shape == (4, 16 + 4 * d)  # 12 states, 4 integrals, the d commands still on their way
    # the delay-augmented design on a model whose input acts at once must reduce to the delay-free one's
    # first-step behaviour: with the queue empty, the delayed design still acts on the same state feedback sign
    c0, c1 = linear.LQRHover(model, linear.LQRWeights(delay_steps=0)), linear.LQRHover(model, linear.LQRWeights())
    assert np.all(np.sign(c0.K[:, :16])[np.abs(c0.K[:, :16]) > 0.05 * np.abs(c0.K).max()]
                  == np.sign(c1.K[:, :16])[np.abs(c0.K[:, :16]) > 0.05 * np.abs(c0.K).max()])
    with pytest.raises(ValueError, match="delay_steps"):
        linear.LQRWeights(delay_steps=-1)
    with pytest.raises(ValueError, match="LQR weight position_m"):
        linear.LQRWeights(position_m=0.0)
    assert math.isclose(c.rate_hz, 68.0)


@pytest.mark.slow
@pytest.mark.parametrize("variant", ["robot", "actuated"])
def test_lqr_recovers_from_tilt_and_push_like_the_cascaded_controller(variant):
    import dataclasses

    from flapsim import scenario
    from flapsim.hover import sim

    for name in ("tilt", "push"):
        sc = dataclasses.replace(scenario.load(name), controller_kind="lqr", variant=variant)
        s = sim.run(sc).summary
        assert s["controller"] == "LQRHover"
        assert s["position_max_m"] < 0.05 and s["settle_s"] < 1.5, (name, s)
        assert s["min_joint_limit_margin_rad"] > 0, name


def test_delay_aware_lqr_stabilises_the_model_with_that_delay(model):
    """Close the loop on the sampled model with a true d-step input delay, the controller's queue as in update()."""
    for d in (1, 2):
        c = linear.LQRHover(model, linear.LQRWeights(delay_steps=d))
        Ad, Bd = model.discrete(1.0 / c.rate_hz)
        Bd = Bd[:, :len(linear.CONTROLS)]
        x, xi, queue = np.zeros(12), np.zeros(4), np.zeros(4 * d)
        x[linear.STATES.index("roll")] = 0.05
        x[linear.STATES.index("vx")] = 0.1
        x[linear.STATES.index("yaw")] = 0.1
        pending = [np.zeros(4)] * d  # commands on their way, oldest first
        for _ in range(600):
            u = -c.K @ np.concatenate([x, xi, queue])
            xi = xi + np.append(x[:3], x[linear.STATES.index("yaw")]) / c.rate_hz
            queue = np.concatenate([u, queue[:-4]])
            pending.append(u)
            x = Ad @ x + Bd @ pending.pop(0)
        assert np.max(np.abs(x)) < 1e-3, d


def _reading(position, yaw, pitch, rate=(0.0, 0.0, 0.0)):
    from flapsim.hover.control import Reading

    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    R = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    return Reading(0.0, np.asarray(position, dtype=float), np.zeros(3), R, np.asarray(rate, dtype=float))


def test_lqr_acts_in_the_frame_of_the_measured_heading(model):
    """Yaw symmetry: a vehicle turned by a about its setpoint, with a position error e, gets the same
    command as one at heading 0 whose setpoint yaw is -a and whose error is e turned by -a.  The heading
    frame: two vehicles whose yaw errors are both beyond the clip, at headings 0.2 and 0.7 rad past it, with the same
    error in their own heading's frame, get the same command (in the setpoint's frame their errors differ).
    The yaw error's integral grows while it stands."""
    from flapsim.hover.control import Setpoint

    weights = linear.LQRWeights(reference_hz=0.0, delay_steps=0)
    pitch = model.trim.body_pitch
    e, a = np.array([0.02, -0.01, 0.005]), 0.2
    ca, sa = math.cos(a), math.sin(a)
    Rz_a = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
    cmds = []
    h1, h2 = weights.yaw_error_limit_rad + 0.2, weights.yaw_error_limit_rad + 0.7
    Rz = [np.array([[math.cos(h), -math.sin(h), 0], [math.sin(h), math.cos(h), 0], [0, 0, 1]]) for h in (h1, h2)]
    for yaw, sp_yaw, err in ((a, 0.0, e), (0.0, -a, Rz_a.T @ e), (h1, 0.0, Rz[0] @ e), (h2, 0.0, Rz[1] @ e)):
        c = linear.LQRHover(model, weights)
        sp = Setpoint((0.0, 0.0, 0.3), sp_yaw)
        c.reset(model.trim, sp)
        cmds.append(np.array(c.update(_reading(np.array([0.0, 0.0, 0.3]) + err, yaw, pitch), sp).as_tuple()))
    np.testing.assert_allclose(cmds[1], cmds[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(cmds[3], cmds[2], rtol=1e-9, atol=1e-12)
    assert not np.allclose(cmds[2], cmds[0])  # (the yaw error is not the same: a different command)
    split = []
    for yaw in (weights.yaw_error_limit_rad + 0.1, weights.yaw_error_limit_rad + 0.5):
        c = linear.LQRHover(model, weights)
        sp = Setpoint((0.0, 0.0, 0.3), 0.0)
        c.reset(model.trim, sp)
        r = _reading([0.0, 0.0, 0.3], yaw, pitch)
        split.append([c.update(r, sp).split_cycle for _ in range(3)])
    np.testing.assert_allclose(split[0], split[1], rtol=1e-9)
    assert abs(split[0][2] - split[0][1]) > 0 and abs(split[0][2]) > abs(split[0][0])  # the integral acts


def test_frequency_column_follows_lift_proportional_to_frequency_squared(model):
    """At fixed angles the wing speed scales with f, so the mean lift (the weight at trim) scales with f^2:
    d(vz')/df = 2 g / f.  The wake terms (Wagner, Küssner, downwash) make it only approximately so."""
    f = model.trim.command.frequency
    got = model.B[linear.STATES.index("vz"), linear.INPUTS.index("frequency")]
    assert got == pytest.approx(2 * 9.81 / f, rel=0.15)


def test_the_report_counts_wingbeats_whatever_the_maps_period(model):
    """A model from a two-wingbeat map says so, and its modes' wingbeat counts are time x wingbeat frequency
    (they were divided by the map's period, halving them)."""
    import dataclasses
    import re

    two = dataclasses.replace(model, period=2 * model.period)  # the same modes, read as a 2-beat map's
    text = two.report()
    assert "from the 2-wingbeat map" in text
    osc = next(m for m in two.modes(linear.LONGITUDINAL) if m.kind == "unstable oscillatory")
    f = two.trim.command.frequency
    beats = re.search(r"\(beats: period (\d+)", next(ln for ln in text.splitlines() if "unstable oscillatory" in ln))
    assert int(beats.group(1)) == round(osc.period_s * f)
    assert "from the one-wingbeat map" in model.report()


def test_a_negative_multiplier_is_folded_to_its_magnitude_and_nothing_else_moves():
    """A map with a real negative eigenvalue (no real logarithm) becomes one whose eigenvalues are the same but
    that one, now its magnitude; its eigenvectors are unchanged, and a map without one is returned as is."""
    from flapsim.hover.linear import fold_negative

    rng = np.random.default_rng(3)
    V = rng.normal(size=(4, 4))
    lam = np.array([-0.34, 0.70, 1.05, 0.97])
    M = V @ np.diag(lam) @ np.linalg.inv(V)
    F, folded = fold_negative(M)
    assert folded == pytest.approx([-0.34])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(F).real), np.sort(np.abs(lam)), rtol=1e-9)
    np.testing.assert_allclose(F @ V[:, 1:], V[:, 1:] * lam[1:], atol=1e-9)  # the other modes: untouched
    np.testing.assert_allclose(F @ V[:, 0], 0.34 * V[:, 0], atol=1e-9)
    same, none = fold_negative(np.diag([0.5, 0.9]))
    assert none == [] and np.array_equal(same, np.diag([0.5, 0.9]))


def test_folding_a_negative_multiplier_is_stable_beside_a_defective_eigenvalue_one():
    """The augmented one-wingbeat map [[Phi, Gamma], [0, I]]: a position that integrates its velocity (a Jordan
    block at 1) and an input's identity row make eigenvalue 1 defective.  Folding the yaw rate's -0.34 must move
    only that eigenvalue (a rank-one change) and be stable: maps 1e-9 apart fold to maps about 1e-9 apart, and
    the logarithm's input column keeps no position entry that the map does not have.  (Rebuilt from its
    eigendecomposition it was not.)"""
    from flapsim.hover.linear import fold_negative, logm

    T = 0.0294
    Phi = np.array([[1.0, T, 0.0, 0.0],   # x integrates vx
                    [0.0, 0.9, 0.05, 0.0],  # vx
                    [0.0, 0.1, 0.8, 0.0],   # pitch-like
                    [0.0, 0.0, 0.0, -0.34]])  # yaw rate: the negative multiplier
    Gamma = np.array([[0.0], [0.02], [0.01], [0.3]])
    M = np.eye(5)
    M[:4, :4], M[:4, 4:] = Phi, Gamma
    F, folded = fold_negative(M)
    assert folded == pytest.approx([-0.34])
    assert np.linalg.matrix_rank(F - M, tol=1e-12) == 1
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(F).real), np.sort(np.abs(np.linalg.eigvals(M).real)),
                               atol=1e-6)
    rng = np.random.default_rng(5)
    for _ in range(5):
        dM = np.zeros_like(M)
        dM[:4] = rng.normal(0.0, 1e-9, (4, 5))
        F2, _ = fold_negative(M + dM)
        assert np.max(np.abs(F2 - F)) < 1e-7
    L = logm(F) / T
    assert abs(L[0, 4]) < 0.05 * abs(L[1, 4])  # x has no direct input: its B entry stays small against vx's


def test_fold_negative_handles_a_repeated_multiplier_and_refuses_a_defective_one():
    """Two equal negative multipliers (diagonalisable) fold together to their magnitude; a Jordan block at a
    negative multiplier has no spectral projector of full rank and is refused with a named error, not folded
    into a wrong map."""
    from flapsim.hover.linear import fold_negative

    rng = np.random.default_rng(11)
    V = rng.normal(size=(4, 4))
    M = V @ np.diag([-0.3, -0.3, 0.5, 0.9]) @ np.linalg.inv(V)
    F, folded = fold_negative(M)
    assert folded == pytest.approx([-0.3, -0.3])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(F).real), [0.3, 0.3, 0.5, 0.9], atol=1e-8)
    J = np.array([[-0.3, 1.0, 0.0, 0.0], [0.0, -0.3, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0], [0.0, 0.0, 0.0, 0.9]])
    with pytest.raises(ValueError, match="fold_negative"):
        fold_negative(V @ J @ np.linalg.inv(V))


def test_a_repeated_multiplier_returned_as_a_conjugate_pair_still_has_its_real_eigenspace():
    """LAPACK may return a repeated real multiplier as l +- 1e-16j with conjugate eigenvectors v, conj(v): their
    real parts alone are parallel (the fold then called a diagonalisable multiplier defective, on numpy 2.4.6);
    real and imaginary parts together span the real eigenspace."""
    from flapsim.hover.linear import _real_basis

    rng = np.random.default_rng(5)
    a, b = np.linalg.qr(rng.normal(size=(5, 2)))[0].T
    v = (a + 1j * b) * np.exp(0.7j)
    Q = _real_basis(np.stack([v, v.conj()], axis=1))
    assert Q is not None and Q.shape == (5, 2)
    for u in (a, b):  # a and b lie in the basis's span
        np.testing.assert_allclose(Q @ (Q.T @ u), u, atol=1e-12)
    assert _real_basis(np.stack([a + 0j, a * (1 + 1e-12) + 0j], axis=1)) is None  # parallel: no 2-d eigenspace


def test_the_lqr_weights_per_variant_and_where_they_are_used():
    """The robot weighs its body rates at 1 rad/s, the idealised variants at the class default 2 rad/s;
    overrides win; the scenario runner and the tuner's search start use the variant's."""
    import dataclasses

    from flapsim import scenario as scenario_mod
    from flapsim import tune
    from flapsim.hover import sim

    assert linear.LQRWeights().rate_rad_s == 2.0
    assert linear.LQRWeights.for_variant("robot").rate_rad_s == 1.0
    assert linear.LQRWeights.for_variant("actuated") == linear.LQRWeights()
    assert linear.LQRWeights.for_variant("robot", rate_rad_s=3.0).rate_rad_s == 3.0
    assert linear.LQRWeights.for_variant("robot", angle_rad=0.2) == linear.LQRWeights(rate_rad_s=1.0, angle_rad=0.2,
                                                                                      rate_hz=136.0)
    assert linear.LQRWeights.for_variant("robot").rate_hz == 136.0 and linear.LQRWeights().rate_hz == 68.0
    assert tune._defaults("lqr", "robot")["rate_rad_s"] == 1.0
    assert tune._defaults("lqr", "actuated")["rate_rad_s"] == 2.0
    robot = dataclasses.replace(scenario_mod.load("hover"), controller_kind="lqr")
    assert sim.make_controller(robot, 0.0125).weights.rate_rad_s == 1.0
    tuned = dataclasses.replace(robot, lqr={"rate_rad_s": 1.5})
    assert sim.make_controller(tuned, 0.0125).weights.rate_rad_s == 1.5
