"""flapsim view: the closed loop in MuJoCo's passive viewer (here a stand-in viewer: no display in CI)."""

import pytest

from flapsim import cli


class FakeViewer:
    def __init__(self, model, data, close_after=None):
        self.model, self.data, self.syncs, self.closed, self.close_after = model, data, [], False, close_after

    def is_running(self):
        return self.close_after is None or len(self.syncs) < self.close_after

    def sync(self):
        self.syncs.append(float(self.data.time))

    def close(self):
        self.closed = True


def _launch(monkeypatch, **kw):
    opened = []

    def launcher():
        def launch(m, d):
            opened.append(FakeViewer(m, d, **kw))
            return opened[-1]

        return launch

    monkeypatch.setattr(cli, "_viewer_launcher", launcher)
    return opened


def test_view_flies_the_scenario_and_syncs_the_viewer_at_sixty_frames_a_second(monkeypatch, capsys):
    opened = _launch(monkeypatch)
    assert cli.main(["view", "--seconds", "0.2", "--slowdown", "10"]) == 0
    (v,) = opened
    assert v.closed and v.model.nplugin == 1  # the robot on the native step
    # 0.2 s simulated at 10x slower = 2 s of wall time at 60 syncs a second, 1/600 s of simulated time apart
    assert 118 <= len(v.syncs) <= 122
    assert v.syncs[1] - v.syncs[0] == pytest.approx(1 / 600, abs=2e-4)
    assert "simulated 0.20 s" in capsys.readouterr().out


def test_closing_the_viewer_ends_the_run_there(monkeypatch, capsys):
    opened = _launch(monkeypatch, close_after=12)
    assert cli.main(["view", "--seconds", "2", "--slowdown", "1"]) == 0  # 12 syncs: 0.2 s
    out = capsys.readouterr().out
    assert "viewer closed" in out and len(opened[0].syncs) == 12


def test_view_without_a_display_says_so_and_how_to_get_a_video(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert cli.main(["view"]) == 2
    assert "needs a display" in capsys.readouterr().err
