"""flapsim hover --video: a headless MP4 of the flight, slowed down (flapsim.viz.video)."""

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


@pytest.mark.parametrize("name, why", [("out.avi", "ending in .mp4"), ("adir.mp4", "is a directory")])
def test_a_bad_video_path_is_refused_before_any_flight(tmp_path, name, why):
    (tmp_path / "adir.mp4").mkdir()
    r = subprocess.run([sys.executable, "-m", "flapsim", "hover", "--video", str(tmp_path / name)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and why in r.stderr and "Traceback" not in r.stderr
    assert "trim:" not in r.stderr  # refused before the trim
