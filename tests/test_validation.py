"""The validation across kinematics (flapsim robofly --sweep / --sensitivity)."""

import json
import math

import pytest

from flapsim import AeroConfig, Components
from flapsim import validation as V
from flapsim.cli import main
from flapsim.kinematics import ROTATION_TIMINGS


@pytest.mark.parametrize("alpha", [10.0, 30.0, 60.0])
def test_the_steady_revolving_wing_reaches_thin_aerofoil_theory(alpha):
    """Quasi-steady + Wagner, once the Wagner function has reached 1: per strip F_N = 2 pi rho b U^2 sin a cos a
    (eq. 23) and the exact suction F_P = 2 pi rho b U^2 sin^2 a (errata A1) resolve to a vertical force
    2 pi rho b U^2 sin a and no horizontal force (d'Alembert), so C_L = 2 pi sin a and C_D = 0."""
    cl, cd = V.revolving_wing(alpha, strips=8, config=AeroConfig(components=Components.only("quasi_steady", "wagner")))
    assert cl == pytest.approx(2 * math.pi * math.sin(math.radians(alpha)), rel=2e-3)
    assert abs(cd) < 1e-3 * cl


def test_measured_fits_at_45_degrees():
    """Dickinson, Lehmann & Sane 1999's fits at 45 deg: C_L = 1.805, C_D = 1.704 (as quoted with the fits)."""
    cl, cd = V.sane_dickinson_fit(45.0)
    assert cl == pytest.approx(1.805, abs=1e-3) and cd == pytest.approx(1.704, abs=1e-3)


@pytest.mark.slow
def test_sweep_every_case_periodic_and_measurements_only_where_published(capsys):
    assert main(["robofly", "--sweep", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    assert [r["timing"] for r in table["timings"]] == list(ROTATION_TIMINGS)
    for r in table["timings"] + table["amplitudes"]:
        assert 4 <= r["converged_after_cycles"] < 40, r
        assert ("measured_lift_N" in r) == (r.get("timing") == "advanced"), r
    small, large = table["amplitudes"]
    assert large["lift_N"] > small["lift_N"] > 0  # more stroke, more lift
    rev = {r["alpha_deg"]: r for r in table["revolving"]}
    assert rev[0]["C_L"] == pytest.approx(0.0, abs=1e-9) and abs(rev[90]["C_L"]) < 1e-6


def test_a_sensitivity_case_whose_wake_drifts_is_reported_as_drifting_not_a_failed_table(monkeypatch):
    """The first round's wake never settles (tests/test_wake_periodic.py): its row is its 40th cycle (the
    error's own means: the case is flown once), marked so, and any other case that does not settle still fails
    with the named error."""
    import types

    from flapsim import robofly as rf
    from flapsim import validation

    calls = []

    def fake_run(cycles=None, **kw):
        calls.append(cycles)
        if cycles is None:
            raise rf.NotPeriodicError("did not settle", lift=0.1, drag=0.2, cycles=rf.MAX_CYCLES)
        return types.SimpleNamespace(cycle_mean_lift=0.3, cycle_mean_drag=0.4)

    monkeypatch.setattr(rf, "run", fake_run)
    row = validation._periodic(None, "x", may_drift=True)
    assert calls == [None]  # (flown once: the error carries the last cycle's means)
    assert row["converged_after_cycles"] is None and row["lift_N"] == 0.1 and row["drag_N"] == 0.2
    text = validation.format_table({"rows": [dict(row, input="wake", value="first round", lift_change=0.0,
                                                  drag_change=0.0)]})
    assert "still drifting: its 40th (last) cycle" in text
    with pytest.raises(rf.NotPeriodicError):
        validation._periodic(None, "y")


def test_a_run_that_does_not_settle_reports_its_last_cycles_means():
    """NotPeriodicError carries the last cycle's mean lift and drag: those of the same run flown for that
    fixed number of cycles."""
    from flapsim import robofly as rf

    with pytest.raises(rf.NotPeriodicError) as err:
        rf.run(kutta_fraction=0.5, cycles=None, max_cycles=4, tolerance=1e-15)
    fixed = rf.run(kutta_fraction=0.5, cycles=4)
    assert err.value.cycles == 4
    assert err.value.lift == pytest.approx(fixed.cycle_mean_lift, rel=1e-12)
    assert err.value.drag == pytest.approx(fixed.cycle_mean_drag, rel=1e-12)
