"""The Robofly validation (paper Sections 8-10) in MuJoCo, stage by stage."""

import json

import numpy as np
import pytest

from flapsim import robofly
from flapsim.cli import main

F = robofly.FREQUENCY_HZ


@pytest.fixture(scope="module")
def stages():
    return robofly.build_up()


def test_full_model_periodic_lift_is_within_15_percent_of_the_measurement(stages):
    """Measured mean lift 0.40 N (paper Section 9.1).  The margin, 15 %, is the spread that the
    approximate inputs alone give (README, sensitivity table: stroke sharpness, flip timing, planform)."""
    best = stages["+ added mass, 1/2 KJ"]
    assert best.cycle_mean_lift == pytest.approx(robofly.MEASURED_LIFT_N, rel=0.15)


def test_every_stage_flies_to_its_periodic_state(stages):
    for name, r in stages.items():
        assert r.converged_after is not None and robofly.PAPER_WINDOW_CYCLES <= r.converged_after < 40, name
        assert r.steps == r.converged_after * r.steps_per_cycle == len(r.lift)
        c = r.cycle_means(r.lift)
        assert abs(c[-1] - c[-2]) <= robofly.PERIODIC_TOLERANCE * abs(c[-1]), name
    # the wake-free stages repeat from the second cycle; the returning wake takes longer
    assert stages["quasi-steady"].converged_after == robofly.PAPER_WINDOW_CYCLES


def test_the_periodic_state_does_not_depend_on_the_run_length(stages):
    """Flying on past convergence changes nothing: the per-cycle means of a 24-cycle run stay put."""
    best = stages["+ added mass, 1/2 KJ"]
    long = robofly.run(kutta_fraction=0.5, cycles=24)
    c = long.cycle_means(long.lift)
    assert c[-1] == pytest.approx(best.cycle_mean_lift, rel=0.005)
    assert np.ptp(c[12:]) <= 0.005 * abs(c[-1])


def test_stage_by_stage_behaviour_matches_the_paper(stages):
    lift = {k: r.cycle_mean_lift for k, r in stages.items()}  # periodic state
    # quasi-steady overpredicts by about a factor of two (Section 9.1, Fig. 9)
    assert 1.5 < lift["quasi-steady"] / robofly.MEASURED_LIFT_N < 2.5
    # Polhamus cancels the lift peak at rotation (Figs. 9-11): compare peaks near reversal
    t = stages["quasi-steady"].t
    phase = t * F * 2
    near_rev = np.abs(phase - np.round(phase)) < 0.12
    peak_qs = stages["quasi-steady"].lift[near_rev].max()
    peak_p = stages["+ Polhamus"].lift[near_rev].max()
    assert peak_p < 0.6 * peak_qs
    # ... and changes the mid-stroke lift little (the wing is at 45 deg)
    mid = np.abs(phase - np.floor(phase) - 0.5) < 0.1
    qs_mid, p_mid = stages["quasi-steady"].lift[mid].mean(), stages["+ Polhamus"].lift[mid].mean()
    assert abs(p_mid / qs_mid - 1) < 0.15
    # the primary wake lowers the lift and delays it: lift grows through the translation (Fig. 13)
    assert lift["+ primary wake"] < 0.85 * lift["+ Polhamus"]
    wag = stages["+ primary wake"]
    later = phase >= 1
    early_half = later & ((phase % 1) > 0.25) & ((phase % 1) < 0.45)
    late_half = later & ((phase % 1) > 0.55) & ((phase % 1) < 0.75)
    assert wag.lift[late_half].mean() > wag.lift[early_half].mean()
    # the secondary wake lowers mid-stroke lift, and is exactly zero in the first stroke (Fig. 14)
    assert lift["+ secondary wake"] < lift["+ primary wake"]
    sw = stages["+ secondary wake"]
    first = sw.t * F * 2 < 1
    assert not np.any(sw.lift_by["kussner"][first])
    assert np.any(sw.lift_by["kussner"][~first])
    # the Kutta-Joukowski added mass integrates to zero over the cycles: 1/2 of it changes the mean little
    assert abs(lift["+ added mass, 1/2 KJ"] - lift["+ added mass"]) < 0.01 * lift["+ added mass"]


def test_servos_track_the_commanded_kinematics(stages):
    assert max(r.tracking_deg for r in stages.values()) < 0.5


def test_converged_in_timestep_and_strips(stages):
    """Halving the timestep or doubling the strips moves the mean lift by less than 1 %."""
    base = stages["+ added mass"].window_mean()
    fine = robofly.run(timestep=0.003).mean_lift
    strips = robofly.run(strips=40).mean_lift
    assert fine == pytest.approx(base, rel=0.01)
    assert strips == pytest.approx(base, rel=0.01)


def test_mujoco_fluid_comparison_runs_on_the_same_kinematics():
    r = robofly.run(mujoco_fluid=True, cycles=1)
    assert np.all(np.isfinite(r.lift)) and np.all(np.isfinite(r.drag))
    assert r.tracking_deg < 0.5
    assert abs(r.mean_drag) > 0  # MuJoCo's ellipsoid model does push on the wing


def test_cli_json(tmp_path, capsys):
    assert main(["robofly", "--json", "--cycles", "1", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("mean_lift_N", "mean_drag_N", "measured_mean_lift_N", "measured_mean_drag_N", "stages", "wall_s"):
        assert key in out
    assert set(out["stages"]) == set(robofly.STAGES)
    assert out["measured_mean_lift_N"] == 0.40 and out["measured_mean_drag_N"] == 0.60
    traces = np.load(tmp_path / "robofly_traces.npz")
    # the traces file holds the same numbers as the summary, per component too
    assert float(np.mean(traces["plus_added_mass_1_2_kj__lift"])) == pytest.approx(out["mean_lift_N"], rel=1e-12)
    parts = sum(traces[f"plus_added_mass_1_2_kj__lift_{c}"] for c in robofly.COMPONENT_NAMES)
    np.testing.assert_allclose(parts, traces["plus_added_mass_1_2_kj__lift"], rtol=1e-9, atol=1e-12)


def test_cli_compares_with_the_measurement_only_for_its_own_timing(tmp_path, capsys):
    """Robofly's measured 0.40 / 0.60 N are for the advanced rotation (paper Section 9): another timing gets no
    'vs measured' figure (it printed one for every timing)."""
    assert main(["robofly", "--json", "--cycles", "1", "--timing", "delayed", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lift_error_vs_measured"] is None and out["measured_timing"] == "advanced"
    assert main(["robofly", "--cycles", "1", "--timing", "delayed", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "vs measured" not in text and "no comparison" in text
    assert main(["robofly", "--json", "--cycles", "1", "--out", str(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)["lift_error_vs_measured"] is not None


def test_cli_reports_the_periodic_state_and_the_papers_window(tmp_path, capsys):
    assert main(["robofly", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    full = out["stages"]["+ added mass, 1/2 KJ"]
    assert out["cycle_mean_lift_N"] == full["cycle_mean_lift_N"] and out["cycle_mean_drag_N"] == full["cycle_mean_drag_N"]
    assert out["converged_after_cycles"] == full["converged_after_cycles"] >= 4
    assert full["window_mean_lift_N"] is not None
    assert main(["robofly", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "periodic state" in text and "converged after" in text and "paper's window" in text


def test_cli_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit):
        main(["robofly", "--timing", "sideways"])
    with pytest.raises(SystemExit):
        main(["robofly", "--cycles", "-1"])
    assert "cycles" in capsys.readouterr().err


def test_a_run_can_start_elsewhere_in_the_cycle():
    r = robofly.run(start_phase=-0.04, cycles=0.3)
    assert r.tracking_deg < 0.5  # the joints start on the pattern, angle and rate
    assert abs(r.lift[0]) > 0  # mid-flip: the impulsive start has a force to act on


def _early_peaks(r, start_phase, strokes):
    """Peak lift in the first quarter of each stroke (stroke k spans cycle phase [k/2, k/2 + 1/2))."""
    ph = r.t * robofly.FREQUENCY_HZ + start_phase
    return [float(r.lift[(ph >= k / 2) & (ph < k / 2 + 0.125)].max()) for k in range(strokes)]


def test_an_impulsive_start_suppresses_the_first_strokes_peak_through_the_wagner_function():
    """Paper Section 9 / Fig. 13: the first stroke's early peak is lower (the impulsive-start Wagner step);
    later strokes restart the wake state at reversal with only the step change carried (Section 6.6)."""
    wake = ("quasi_steady", "polhamus", "wagner")
    started = robofly.run(components=wake, start_phase=0.1, cycles=1.4)  # moving at t = 0, in translation
    first, second, third = _early_peaks(started, 0.1, 3)
    assert first < 0.92 * second and abs(second - third) < 0.01 * second
    # the same run without the primary wake has no such difference, and neither has a start at rest
    qs = robofly.run(components=("quasi_steady", "polhamus"), start_phase=0.1, cycles=1.4)
    a, b, _ = _early_peaks(qs, 0.1, 3)
    assert abs(a - b) < 0.01 * b
    rest = robofly.run(components=wake, cycles=1.4)
    a, b, _ = _early_peaks(rest, 0.0, 3)
    assert abs(a - b) < 0.01 * b


def test_the_first_strokes_peak_line_counts_strokes_from_the_start_phase():
    """flapsim robofly's 'first stroke's starting peak / later ones' with --start-phase: stroke k spans cycle
    phase [k/2, k/2 + 1/2) (it put stroke 0 at t = 0 whatever the start phase): the same ratio as the
    per-stroke peaks taken directly."""
    from flapsim.cli import _features

    runs = {name: robofly.run(components=comps, kutta_fraction=kf, start_phase=0.1, cycles=1.4)
            for name, (comps, kf, _) in robofly.STAGES.items() if name in ("quasi-steady", "+ Polhamus",
                                                                           "+ added mass, 1/2 KJ")}
    feat = _features(runs, robofly.FREQUENCY_HZ, 0.1)
    first, *later = _early_peaks(runs["+ added mass, 1/2 KJ"], 0.1, 3)
    assert feat["first_stroke_early_peak_over_later"] == pytest.approx(first / np.mean(later), rel=1e-12)


def test_the_wake_log_shows_the_first_rounds_loop_and_the_settled_wake(capsys):
    """Per stroke, at the max-chord strip: the first round's filaments keep their strength while u_i falls
    (the loop of issue 11); flapsim's filaments and descent repeat stroke after stroke."""
    assert main(["robofly", "--wake-log", "--wake", "first-round", "--cycles", "8", "--json"]) == 0
    old = json.loads(capsys.readouterr().out)["strokes"]
    g = [r["filament_gamma_m2_s"][0] for r in old[1:]]
    assert np.ptp(g) < 0.01 * g[0]  # the same strength every stroke (to the servo tracking): wakeless shedding
    assert old[-1]["downwash_m_s"] < 0.9 * old[1]["downwash_m_s"]  # while u_i falls with the lift
    assert main(["robofly", "--wake-log", "--cycles", "12", "--json"]) == 0
    new = json.loads(capsys.readouterr().out)["strokes"]
    assert len(new) == 23 and len(new[-1]["filament_z_m"]) == 10
    assert new[-1]["downwash_m_s"] == pytest.approx(new[-3]["downwash_m_s"], rel=1e-3)
    assert new[-1]["filament_gamma_m2_s"][0] == pytest.approx(new[-3]["filament_gamma_m2_s"][0], rel=1e-3)
    assert all(z1 > z2 for z1, z2 in zip(new[-1]["filament_z_m"], new[-1]["filament_z_m"][1:]))  # newest highest


def test_the_phase_averaged_cycle_is_the_mean_of_the_cycles_after_the_first():
    """The figure's one cycle (as the paper plots its forces): the cycles after the start from rest averaged at
    equal phase.  Checked against the cycle means (the phase average's mean is their mean) and against the
    cycles themselves (the band holds every one of them)."""
    r = robofly.run(kutta_fraction=0.5, cycles=3)
    x, mean, lo, hi, n = r.phase_average(r.lift)
    spc = r.steps_per_cycle
    assert n == 2 and len(x) == len(mean) == spc and x[0] == 0.0 and x[-1] == pytest.approx(1 - 1 / spc)
    assert float(np.mean(mean)) == pytest.approx(float(np.mean(r.cycle_means(r.lift)[1:])), rel=1e-12)
    cycles = r.lift[spc:3 * spc].reshape(2, spc)
    np.testing.assert_allclose(mean, cycles.mean(axis=0), rtol=0, atol=1e-15)
    assert np.all(lo <= cycles) and np.all(cycles <= hi) and np.all(lo <= mean) and np.all(mean <= hi)
