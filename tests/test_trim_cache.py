"""The hover trim kept between runs (flapsim.hover.trim_cache)."""

import numpy as np
import pytest

from flapsim.aero import AeroConfig
from flapsim.hover import sim, trim, trim_cache


def _twice(tmp_path, monkeypatch, get, memo, prefix, module, solver):
    """``get()`` on an empty cache, then again as a new process would (``memo`` emptied) with ``module.solver``
    made to fail: (first, again)."""
    monkeypatch.setenv("FLAPSIM_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(sim, "_TRIMS", {})
    monkeypatch.setattr(sim, "_LINEAR", {})
    first = get()
    assert list(tmp_path.glob(f"{prefix}-*.json"))
    monkeypatch.setattr(sim, memo, {})  # a new process, as it were

    def fail(*a, **k):
        raise AssertionError(f"{module.__name__}.{solver} ran again")

    monkeypatch.setattr(module, solver, fail)
    return first, get()


def test_a_cached_trim_is_the_solved_one_and_no_solve_runs(tmp_path, monkeypatch):
    first, again = _twice(tmp_path, monkeypatch, lambda: sim.trim_for("robot", AeroConfig()), "_TRIMS", "trim",
                          trim, "solve")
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

    first, again = _twice(tmp_path, monkeypatch, lambda: sim.linear_for("robot", AeroConfig()), "_LINEAR", "linear",
                          linear, "linearise")
    for name in ("A", "B", "Phi", "Gamma"):
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name))
    assert again.inputs == first.inputs and again.period == first.period
    assert again.trim.command == first.trim.command
