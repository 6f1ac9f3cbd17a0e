"""The hover trim kept between runs (flapsim.hover.trim_cache)."""

import numpy as np
import pytest

from flapsim.aero import AeroConfig
from flapsim.hover import sim, trim, trim_cache


def test_a_cached_trim_is_the_solved_one_and_no_solve_runs(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAPSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(sim, "_TRIMS", {})
    first = sim.trim_for("robot", AeroConfig())
    assert list(tmp_path.glob("trim-*.json"))
    monkeypatch.setattr(sim, "_TRIMS", {})  # a new process, as it were

    def no_solve(*a, **k):
        raise AssertionError("the trim was solved again")

    monkeypatch.setattr(trim, "solve", no_solve)
    again = sim.trim_for("robot", AeroConfig())
    assert again.command == first.command and again.body_pitch == first.body_pitch
    np.testing.assert_array_equal(again.derivatives, first.derivatives)


def test_the_key_follows_the_vehicle_and_the_configuration():
    from flapsim.hover.vehicle import Hummingbird

    a, b = Hummingbird("robot"), Hummingbird("robot", randomize=3)
    s = {"beats": 2}
    assert trim_cache.key(a.model, AeroConfig(), s) != trim_cache.key(b.model, AeroConfig(), s)
    assert trim_cache.key(a.model, AeroConfig(), s) != trim_cache.key(a.model, AeroConfig(kutta_fraction=0.5), s)
    assert trim_cache.key(a.model, AeroConfig(), s) == trim_cache.key(Hummingbird("robot").model, AeroConfig(), s)


@pytest.mark.parametrize("setting", ["off", ""])
def test_the_cache_can_be_switched_off(setting, monkeypatch):
    monkeypatch.setenv("FLAPSIM_CACHE_DIR", setting)
    assert trim_cache.cache_dir() is None and trim_cache.load("x" * 64, object) is None


def test_a_damaged_cache_file_is_ignored(tmp_path, monkeypatch):
    from flapsim.hover.drive import VoltageCommand

    monkeypatch.setenv("FLAPSIM_CACHE_DIR", str(tmp_path))
    k = "ab" * 32
    (tmp_path / f"trim-{k[:32]}.json").write_text("{ not json")
    assert trim_cache.load(k, VoltageCommand) is None


def test_a_cached_linear_model_is_the_identified_one_and_no_flight_runs(tmp_path, monkeypatch):
    from flapsim.hover import linear

    monkeypatch.setenv("FLAPSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(sim, "_TRIMS", {})
    monkeypatch.setattr(sim, "_LINEAR", {})
    first = sim.linear_for("robot", AeroConfig())
    assert list(tmp_path.glob("linear-*.json"))
    monkeypatch.setattr(sim, "_LINEAR", {})  # a new process, as it were

    def no_flights(*a, **k):
        raise AssertionError("the linear model was identified again")

    monkeypatch.setattr(linear, "linearise", no_flights)
    again = sim.linear_for("robot", AeroConfig())
    for name in ("A", "B", "Phi", "Gamma"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    assert again.inputs == first.inputs and again.period == first.period
    assert again.trim.command == first.trim.command
