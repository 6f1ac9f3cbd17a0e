"""The cascaded controller's allocation and heading frame, on a synthetic trim (no simulation); then the
derivatives sim.make_controller gives it (the nominal robot's trim); last, flights of the robot: its
controller's rate, its position integral's band and its position damping."""

import dataclasses
import math

import numpy as np
import pytest

from flapsim import scenario as scenario_mod
from flapsim.hover import sim
from flapsim.hover.control import CascadedHover, HoverGains, Reading, Setpoint
from flapsim.hover.drive import VoltageCommand
from flapsim.hover.trim import Trim

# d(F_z, M_x, M_y, M_z)/d(amplitude, differential, bias, split): the nominal robot's diagonal (model README)
# with the cross-coupling of an asymmetric robot: the split cycle moves roll and pitch as well as yaw
D = np.array([[2.4e-2, 0.0, 1e-4, 0.0],
              [0.0, 1.2e-3, 0.0, 4e-3],
              [1e-5, 0.0, 6.7e-4, -3e-3],
              [0.0, 1e-5, 2e-5, 1.0e-2]])


def _controller(split: float = 0.0):
    trim = Trim(VoltageCommand(amplitude=8.66, split_cycle=split), 0.0, np.zeros(6), D, 0.1221, 2, 0)
    c = CascadedHover(mass=0.01245)
    c.reset(trim, Setpoint())
    return c


def test_the_allocation_is_exact_and_gives_yaw_up_first_when_the_split_saturates():
    """Within the limits the allocation is the inverse of the control derivatives; where the split cycle
    saturates, the thrust, roll and pitch moments still come out as asked (D du, row by row), the split at its
    limit, where the plain inverse, clipped, leaves the split's cross-coupling in roll and pitch."""
    c = _controller()
    small = np.array([1e-3, 1e-6, -1e-6, 1e-5])
    np.testing.assert_allclose(D @ c._allocate(small), small, rtol=1e-12, atol=1e-15)
    big = np.array([1e-3, 1e-6, -1e-6, 5e-3])  # yaw moment beyond the split's 0.15 reach (1.5e-3 N m)
    du = c._allocate(big)
    assert du[3] == pytest.approx(0.15)
    np.testing.assert_allclose((D @ du)[:3], big[:3], rtol=1e-12, atol=1e-15)
    plain = np.linalg.solve(D, big)
    plain[3] = 0.15
    assert np.max(np.abs((D @ plain)[1:3] - big[1:3])) > 1e-4  # (what it replaces: far off in roll, pitch)


@pytest.mark.parametrize("split", [-0.02, 1e-4])
def test_with_a_trimmed_split_the_allocation_saturates_at_the_limits_themselves(split):
    """A trim with its own split cycle (an orbit's is about 1e-4): within the limits the plain inverse,
    bit for bit (no re-solve at round-off); beyond either limit the split stops at it, thrust, roll and pitch
    as asked."""
    c = _controller(split)
    small = np.array([1e-3, 1e-6, -1e-6, 1e-5])
    np.testing.assert_array_equal(c._allocate(small), c._alloc @ small)
    for sign in (1.0, -1.0):
        big = np.array([1e-3, 1e-6, -1e-6, sign * 5e-3])
        du = c._allocate(big)
        assert split + du[3] == pytest.approx(sign * 0.15, abs=1e-15)
        np.testing.assert_allclose((D @ du)[:3], big[:3], rtol=1e-12, atol=1e-15)


def _reading(yaw: float, position) -> Reading:
    cy, sy = math.cos(yaw), math.sin(yaw)
    R = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return Reading(0.0, np.asarray(position, dtype=float), np.zeros(3), R, np.zeros(3))


def test_the_tilt_points_where_the_vehicle_must_go_whatever_its_heading():
    """A vehicle turned 90 deg from its setpoint's heading, 2 cm short of it in world x: it must tilt towards
    +x (world), which is its own -y: a roll, not the pitch that the setpoint's frame would ask for; the heading
    error reaches the yaw loop only up to its clip (the yaw moment the same at 90 deg as at 0.3 rad)."""
    c = _controller()
    c.update(_reading(math.pi / 2, (-0.02, 0.0, 0.3)), Setpoint())
    tilt = c.last["roll_des"], c.last["pitch_des"]
    assert tilt[0] > 1e-3 and abs(tilt[1]) < 1e-9, tilt  # (a positive roll turns the body z towards body -y)
    m90 = c.last["moment_Nm"][2]
    c2 = _controller()
    c2.update(_reading(0.3, (-0.02, 0.0, 0.3)), Setpoint())
    assert m90 == pytest.approx(c2.last["moment_Nm"][2], rel=1e-2)  # (the tilts differ: a little in E_z)


def test_given_derivatives_the_allocation_inverts_them_not_the_trims():
    """A randomised robot's controller allocates on the nominal derivatives (sim.make_controller): with
    ``derivatives`` given, the allocation is their inverse, saturated or not, whatever the trim's; bad ones are
    refused before any flight."""
    D_own = D.copy()
    D_own[3, 0] = 5e-3  # the drawn robot's own: amplitude coupled into yaw,
    D_own[1, 0] = 2e-3  # and into roll (a row the saturated re-solve uses)
    trim = Trim(VoltageCommand(amplitude=8.66), 0.0, np.zeros(6), D_own, 0.1221, 2, 0)
    c = CascadedHover(mass=0.01245, derivatives=D)
    c.reset(trim, Setpoint())
    small = np.array([1e-3, 1e-6, -1e-6, 1e-5])
    np.testing.assert_allclose(D @ c._allocate(small), small, rtol=1e-12, atol=1e-15)
    assert not np.allclose(D_own @ c._allocate(small), small, rtol=1e-3)
    big = np.array([1e-3, 1e-6, -1e-6, 5e-3])
    du = c._allocate(big)
    assert du[3] == pytest.approx(0.15)
    np.testing.assert_allclose((D @ du)[:3], big[:3], rtol=1e-12, atol=1e-15)
    # a trim with a common split of -0.1: the split saturates where the waveform does, at 0.15 - 0.1
    c.reset(Trim(VoltageCommand(amplitude=8.66, split_cycle=0.01, common_split=-0.1), 0.0, np.zeros(6), D_own,
                 0.1221, 2, 0), Setpoint())
    du = c._allocate(big)
    assert 0.01 + du[3] == pytest.approx(0.05)
    np.testing.assert_allclose((D @ du)[:3], big[:3], rtol=1e-12, atol=1e-15)
    for bad in (np.zeros((3, 4)), np.full((4, 4), np.nan), np.zeros((4, 4))):  # shape, NaN, singular
        with pytest.raises(ValueError, match="derivatives"):
            CascadedHover(derivatives=bad)


def test_a_randomised_robots_cascaded_controller_allocates_on_the_nominal_robots_derivatives():
    sc = dataclasses.replace(scenario_mod.load("hover"), randomize_vehicle=True, seed=0, controller_kind="cascaded")
    c = sim.make_controller(sc, 0.0125)
    np.testing.assert_array_equal(c.derivatives, sim.trim_for("robot", sc.aero_config()).derivatives)


def test_the_robots_cascaded_controller_runs_four_times_a_wingbeat_and_holds_randomised_seed_0():
    """The robot's gains update four times a wingbeat (the idealised variants' twice); the rate setting takes
    effect, and randomised seed 0, on its levelled orbit, holds at either rate over 3.5 s.  (Before the level
    trim, its hover tilted 2.3 deg in pitch, and at twice a wingbeat a roll oscillation grew in it until it
    rocked by 11.8 deg over the same 3.5 s: README, "Four updates a wingbeat".)"""
    assert HoverGains.for_variant("robot").rate_hz == 136.0 and HoverGains.for_variant("actuated").rate_hz == 68.0
    sc = dataclasses.replace(scenario_mod.load("hover"), randomize_vehicle=True, seed=0, controller_kind="cascaded",
                             seconds=3.5)
    fast = sim.run(sc).summary
    slow = sim.run(dataclasses.replace(sc, gains={"rate_hz": 68.0})).summary
    assert fast["controller_updates_per_wingbeat"] == 4 and slow["controller_updates_per_wingbeat"] == 2
    assert fast["start"]["common_split"] < 0.0  # (levelled: -0.033)
    # (measured from 1 s to 3.5 s: 2.2 deg at 136 Hz, 2.7 deg at 68 Hz; 5 deg is the acceptance's whole tilt)
    assert fast["max_rocking_deg"] < 4.0 and slow["max_rocking_deg"] < 4.0, (fast["max_rocking_deg"],
                                                                            slow["max_rocking_deg"])


def test_the_robots_cascaded_integral_holds_a_steady_headwind():
    """The gust scenario's steady 0.3 m/s headwind alone, 4 s: it pushes the nominal robot past 4 cm before the
    position integral catches up.  With the default band (0.04 m) the integral then stops, and the robot stays
    some 8 cm downwind; with the robot's (0.10 m) it keeps integrating and brings the robot back."""
    assert HoverGains.for_variant("robot").integral_band_m == 0.10 and HoverGains().integral_band_m == 0.04
    base = dataclasses.replace(scenario_mod.load("gust"), controller_kind="cascaded", wind_gust=(0.0, 0.0, 0.0),
                               gust_duration_s=0.0, seconds=4.0)

    def late_error(**gains):  # the mean distance from the setpoint over the last 0.5 s, m
        r = sim.run(dataclasses.replace(base, gains=gains))
        late = np.asarray(r.t) >= 3.5
        return float(np.mean(np.linalg.norm(np.asarray(r.position)[late] - np.asarray(r.setpoint)[late], axis=1)))

    robot, narrow = late_error(), late_error(integral_band_m=0.04)
    assert narrow > 0.06, narrow  # locked out: the headwind's offset stays (measured 8.6 cm)
    assert robot < 0.02, robot  # integrated away (measured 1.0 cm)


@pytest.mark.slow
def test_the_robots_position_damping_rocks_randomised_robots_less_than_the_tunes():
    """Randomised seeds 0, 8 and 9 rock less, on the mean, with the robot's position damping (1.10, integral 0.20
    Hz) than with the one the tune found (1.63, integral 0.134 Hz), and each stays inside the acceptance's 5 deg.
    (Before the level trim seeds 8 and 9 hovered 3-4 deg off the vertical, and the tune's damping took them past
    5 deg: README, "Position damping".)  The mean of three robots, not one robot's figure: a single seed's rocking
    moves by up to a third with the machine's round-off (seed 8: 2.1 against 3.5 deg on one machine, 2.3 against
    2.5 on another), the mean of the three by under a tenth."""
    g = HoverGains.for_variant("robot")
    assert (g.position_damping, g.position_integral_hz) == (1.10, 0.20)
    robot, tuned = [], []
    for seed in (0, 8, 9):
        sc = dataclasses.replace(scenario_mod.load("hover"), randomize_vehicle=True, seed=seed,
                                 controller_kind="cascaded")
        r = sim.run(sc).summary
        assert r["max_tilt_deg"] < 5.0, (seed, r["max_tilt_deg"])
        robot.append(r["max_rocking_deg"])
        tuned.append(sim.run(dataclasses.replace(sc, gains={"position_damping": 1.631541,
                                                            "position_integral_hz": 0.134327})).summary[
            "max_rocking_deg"])
    # (measured over the 6 s, levelled, seeds 0, 8, 9: 2.4, 2.1, 2.0 against 2.3, 3.5, 3.2 deg on one machine, means
    # 2.2 and 3.0; 2.1, 2.3, 1.9 against 3.0, 2.5, 3.2 on another, means 2.1 and 2.9)
    assert np.mean(robot) < np.mean(tuned) - 0.4, (robot, tuned)
