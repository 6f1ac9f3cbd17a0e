"""Figures and videos: flapsim hover --video (a headless MP4), --plot, --rrd-every, and the Robofly figure."""

import json
import subprocess
import sys

import numpy as np
import pytest

av = pytest.importorskip("av")


def test_a_headless_video_of_the_flight_decodes_with_the_frames_it_says(tmp_path):
    path = tmp_path / "hover.mp4"
    r = subprocess.run([sys.executable, "-m", "flapsim", "hover", "--seconds", "0.1", "--video", str(path), "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads(r.stdout)
    # 0.1 s simulated, 10x slower at 30 frames a second: a frame every 1/300 s of simulated time
    assert 30 <= s["video"]["frames"] <= 31
    with av.open(str(path)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        assert float(c.streams.video[0].average_rate) == 30
    assert len(frames) == s["video"]["frames"]
    assert frames[0].shape == (360, 480, 3)
    assert float(np.std(frames[0])) > 5.0  # a scene, not a blank frame
    assert float(np.mean(np.abs(frames[-1].astype(float) - frames[0]))) > 0.5  # the wings moved


def test_robofly_video_of_the_full_model_run_decodes_with_its_frames(tmp_path):
    """flapsim robofly --video: the full-model run from Robofly's side camera, 4x faster than real time by
    default (its 5.95 s wingbeat in 1.5 s of video)."""
    path = tmp_path / "robofly.mp4"
    r = subprocess.run([sys.executable, "-m", "flapsim", "robofly", "--cycles", "1", "--video", str(path), "--json",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    v = json.loads(r.stdout)["video"]
    # one cycle (1 / 0.168 s simulated) at 30 frames a second of video, 4x faster: 30 * 5.95 / 4 frames
    assert v["slowdown"] == 0.25 and abs(v["frames"] - 30 / 0.168 / 4) <= 1.5
    with av.open(str(path)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == v["frames"] and float(np.std(frames[0])) > 2.0  # a scene (a blank frame is 0)
    assert float(np.mean(np.abs(frames[len(frames) // 2].astype(float) - frames[0]))) > 0.5  # the wing moved


@pytest.mark.parametrize("name, why", [("out.avi", "ending in .mp4"), ("adir.mp4", "is a directory")])
def test_a_bad_video_path_is_refused_before_any_flight(tmp_path, name, why):
    (tmp_path / "adir.mp4").mkdir()
    r = subprocess.run([sys.executable, "-m", "flapsim", "hover", "--video", str(tmp_path / name)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and why in r.stderr and "Traceback" not in r.stderr
    assert "trim:" not in r.stderr  # refused before the trim


def test_hover_plot_writes_the_figure_of_the_run(tmp_path):
    pytest.importorskip("matplotlib")
    path = tmp_path / "hover.png"
    r = subprocess.run([sys.executable, "-m", "flapsim", "hover", "--seconds", "0.2", "--plot", str(path), "--json"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["figure"] == str(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000


def test_hover_rrd_every_overrides_the_scenarios(tmp_path):
    from rerun.chunk import RrdReader

    counts = {}
    for every in (5, 50):
        path = tmp_path / f"h{every}.rrd"
        r = subprocess.run([sys.executable, "-m", "flapsim", "hover", "--seconds", "0.1", "--rrd", str(path),
                            "--rrd-every", str(every), "--json"], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-2000:]
        rows = 0
        for ch in RrdReader(str(path)).stream():
            if ch.entity_path == "/plots/left/lift":
                rows += ch.to_record_batch().num_rows
        counts[every] = rows
    # the 0.1 s flight (1000 steps; the robot starts on its orbit, no held beats): every 5th and every 50th,
    # plus the stroke reversals (about 7) that are always logged; the scenario's own every 10 would give about 107
    assert 200 <= counts[5] <= 215 and 20 <= counts[50] <= 35, counts


def test_robofly_writes_its_one_cycle_figure(tmp_path):
    pytest.importorskip("matplotlib")
    r = subprocess.run([sys.executable, "-m", "flapsim", "robofly", "--out", str(tmp_path)], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    png = tmp_path / "robofly_lift_drag.png"
    assert f"figure: {png}" in r.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
