"""Batched flights (flapsim.hover.batch): forks of one native vehicle in threads give the sequential results."""

import numpy as np
import pytest

from flapsim.coupling import native
from flapsim.hover import batch, linear
from flapsim.hover.drive import VoltageCommand
from flapsim.hover.trim import Trim
from flapsim.hover.vehicle import Hummingbird

pytestmark = pytest.mark.skipif(not native.available(), reason="the native step cannot run here")


def _flight(v, cmd):
    v.reset(cmd, position=(0.0, 0.0, 0.3))
    v.hold(2, cmd.frequency)
    v.release()
    v.fly(300)
    return v.data.qpos.copy()


def test_batched_flights_equal_sequential_ones():
    hb = Hummingbird("robot")
    cmds = [VoltageCommand(amplitude=a, differential=dv, bias=b) for a, dv, b in
            ((8.8, 0.0, 0.0), (9.2, 0.3, 0.0), (8.5, -0.2, 0.4), (9.0, 0.0, -0.3), (8.8, 0.1, 0.1))]
    seq = batch.run(hb, _flight, cmds, threads=1)
    par = batch.run(hb, _flight, cmds, threads=2)
    for a, b in zip(seq, par):
        assert np.array_equal(a, b)
    assert not np.array_equal(seq[0], seq[1])


def test_the_linear_model_is_the_same_flown_in_threads():
    hb = Hummingbird("robot")
    trim = Trim(VoltageCommand(amplitude=8.8, bias=0.03), -0.113, np.zeros(6), np.zeros((6, 6)), hb.weight, 2, 0)
    one = linear.linearise(hb, trim, threads=1, settle=2)
    two = linear.linearise(hb, trim, threads=2, settle=2)
    assert np.array_equal(one.Phi, two.Phi) and np.array_equal(one.Gamma, two.Gamma)


def test_forking_the_python_engine_is_refused():
    with pytest.raises(ValueError, match="native engine"):
        Hummingbird("robot", engine="python").fork()


def test_the_trim_is_the_same_flown_in_threads(monkeypatch):
    from flapsim.hover import trim

    runs = []
    for threads in (1, 2):
        monkeypatch.setattr(batch, "default_threads", lambda threads=threads: threads)
        runs.append(trim.solve(Hummingbird("robot"), settle=2))
    a, b = runs
    assert a.command == b.command and a.body_pitch == b.body_pitch
    assert np.array_equal(a.residual, b.residual) and np.array_equal(a.derivatives, b.derivatives)
