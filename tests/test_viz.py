"""Rerun recordings: what the file holds, read back with rerun.chunk.RrdReader."""

import subprocess
import sys
import warnings

import mujoco
import numpy as np
import pytest

from flapsim import robofly
from flapsim.coupling import Aerodynamics
from flapsim.hover.vehicle import Hummingbird
from flapsim.paths import model_path


def read(path):
    """{entity path: (times in s, rows)} of every temporal column, and the set of all entity paths."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # files of interrupted runs have no footer
        chunks = list(RrdReader(str(path)).stream())
    temporal, paths = {}, set()
    for ch in chunks:
        paths.add(ch.entity_path)
        if ch.is_static or "sim_time" not in ch.timeline_names:
            continue
        rb = ch.to_record_batch()
        t = np.asarray(rb.column("sim_time").cast("int64").to_numpy(), dtype=float) * 1e-9
        data_cols = [n for n in rb.schema.names if ":" in n and not n.startswith("rerun.")]
        rows = {n: rb.column(n).to_pylist() for n in data_cols}
        old_t, old_rows = temporal.get(ch.entity_path, (np.empty(0), {}))
        merged = {n: old_rows.get(n, []) + rows[n] for n in rows}
        temporal[ch.entity_path] = (np.concatenate([old_t, t]), merged)
    return temporal, paths


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "robofly.rrd"
    run = robofly.run(kutta_fraction=0.5, cycles=1.2, rrd=path)
    return path, run, read(path)


def test_recording_holds_the_vehicle_forces_wake_and_plots(recorded):
    path, run, (temporal, paths) = recorded
    for p in ["/world/bodies/wing", "/world/bodies/wing/planform", "/world/bodies/stroke_arm",
              "/world/tip/robofly", "/world/tip_path/robofly", "/world/wake/robofly", "/plots/robofly/lift",
              "/plots/robofly/drag", "/plots/robofly/angles", "/plots/robofly/wake/downwash",
              "/plots/robofly/wake/distance", "/plots/robofly/wake/strokes", "/plots/extra/commanded_deg",
              "/info", "/__properties/summary", "/__properties/flapsim"] + [f"/world/forces/robofly/{c}" for c in robofly.COMPONENT_NAMES + ("total",)]:
        assert p in paths, p
    # one row per accepted step in the time series and the moving bodies
    assert len(temporal["/plots/robofly/lift"][0]) == run.steps
    assert len(temporal["/world/bodies/wing"][0]) == run.steps
    assert len(temporal["/world/forces/robofly/total"][0]) == run.steps
    # the wake filaments are redrawn at each reversal (2 in 1.2 cycles)
    assert len(temporal["/world/wake/robofly"][0]) >= 2
    # the wake states each in their own plot and unit, unscaled: the strokes shed count 0, 1, 2 (they were
    # one plot of m/s, semichords/100 and strokes/10)
    (col,) = temporal["/plots/robofly/wake/strokes"][1].values()
    counts = {v for row in col for v in row}
    assert counts <= {0.0, 1.0, 2.0, 3.0} and max(counts) >= 2


def test_logged_lift_equals_the_simulation_at_the_same_time(recorded):
    _, run, (temporal, _) = recorded
    t, rows = temporal["/plots/robofly/lift"]
    order = np.argsort(t)
    lift = np.array(rows["Scalars:scalars"], dtype=float)[order]
    t = t[order]
    np.testing.assert_allclose(t, run.t, atol=1e-9)
    names = robofly.COMPONENT_NAMES + ("total",)
    np.testing.assert_allclose(lift[:, names.index("total")], run.lift, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(lift[:, names.index("wagner")], run.lift_by["wagner"], rtol=1e-9, atol=1e-12)


def test_every_nth_step_keeps_the_reversals(tmp_path):
    path = tmp_path / "decimated.rrd"
    run = robofly.run(kutta_fraction=0.5, cycles=1.2, rrd=path, rrd_every=50)
    temporal, _ = read(path)
    t = np.sort(temporal["/plots/robofly/lift"][0])
    phase = 2 * robofly.FREQUENCY_HZ * run.t
    assert len(t) < run.steps / 40
    reversal_times = temporal["/world/wake/robofly"][0]
    for tr in reversal_times:
        assert np.min(np.abs(t - tr)) < 2e-9  # the reversal step itself is logged (times in ns)
    assert len(reversal_times) >= 2 and phase[-1] > 2


def _robofly():
    m = mujoco.MjModel.from_xml_path(str(model_path("robofly/robofly.xml")))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    return m, d, Aerodynamics(m)


def _driven(m, d, aero, steps):
    pat, drive = robofly.pattern(), robofly.servos(m)
    for _ in range(steps):
        drive.apply(d, pat(d.time))
        aero.step(d)
        yield


def test_a_run_that_fails_part_way_leaves_a_readable_file(tmp_path):
    from flapsim.viz import RerunRecorder

    path = tmp_path / "failed.rrd"
    m, d, aero = _robofly()
    with pytest.raises(RuntimeError, match="boom"):
        with RerunRecorder(path, aero, batch=100):
            for i, _ in enumerate(_driven(m, d, aero, 1000)):
                if i == 349:
                    raise RuntimeError("boom")
    temporal, _ = read(path)
    assert len(temporal["/plots/robofly/lift"][0]) == 350


def test_a_killed_run_keeps_everything_up_to_the_last_flush(tmp_path):
    """Read the file while the recording is still open (no footer yet), as after a kill."""
    from flapsim.viz import RerunRecorder

    path = tmp_path / "killed.rrd"
    m, d, aero = _robofly()
    rec = RerunRecorder(path, aero, batch=100)
    for _ in _driven(m, d, aero, 250):
        pass
    temporal, _ = read(path)  # two batches flushed, 50 rows still buffered
    assert len(temporal["/plots/robofly/lift"][0]) == 200
    rec.close()


def test_without_a_recording_rerun_is_not_imported():
    code = ("import sys; from flapsim import robofly; robofly.run(cycles=0.05); "
            "print('rerun' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_bad_recorder_options_are_rejected(tmp_path):
    from flapsim.viz import RerunRecorder

    m = mujoco.MjModel.from_xml_path(str(model_path("robofly/robofly.xml")))
    aero = Aerodynamics(m)
    for kwargs, words in ((dict(every=0), "every"), (dict(batch=0), "batch"), (dict(force_scale=-1.0), "force_scale")):
        with pytest.raises(ValueError, match=words):
            RerunRecorder(tmp_path / "x.rrd", aero, **kwargs)


def test_hover_recording_has_the_body_path_setpoint_and_commands(tmp_path):
    import dataclasses

    from flapsim import scenario
    from flapsim.hover import sim

    path = tmp_path / "hover.rrd"
    sc = dataclasses.replace(scenario.load("hover"), seconds=0.15, controller_kind="cascaded")  # (its attitude error)
    r = sim.run(sc, rrd=path)
    temporal, paths = read(path)
    for p in ("/world/body", "/world/setpoint", "/world/body_path", "/plots/extra/wingbeat", "/plots/extra/position_m",
              "/world/bodies/torso", "/world/forces/left/total", "/world/forces/right/total", "/plots/left/lift",
              "/plots/extra/attitude_deg", "/plots/extra/position_error_m", "/plots/extra/attitude_error_rad"):
        assert p in paths, p
    t, rows = temporal["/world/body"]
    assert len(t) == len(r.t)  # one point per controller update
    pts = np.array([row[0] for row in rows["Points3D:positions"]])[np.argsort(t)]
    np.testing.assert_allclose(pts, r.position, rtol=1e-6, atol=1e-9)  # Rerun stores positions as float32
    # the robot starts on its orbit, seconds into the simulation's clock: the recording counts scenario time,
    # as the run's own rows do (each point goes with the next logged row: within rrd_every steps of it)
    lag = np.sort(t) - r.t
    h = Hummingbird(sc.variant).model.opt.timestep  # (the robot's: 1/(34 x 294) s)
    assert np.all(lag > -1e-9) and np.all(lag < sc.rrd_every * h + 1e-9), lag
    assert r.summary["start"]["from"] == "orbit" and np.min(temporal["/plots/left/lift"][0]) < 1e-3


def test_no_static_component_shadows_a_temporal_one(recorded):
    """Rerun shows static data in place of temporal data of the same component: they must not overlap."""
    from rerun.chunk import RrdReader

    path = recorded[0]
    static, temporal = {}, {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for ch in RrdReader(str(path)).stream():
            cols = {n for n in ch.to_record_batch().schema.names if ":" in n and not n.startswith("rerun.")}
            (static if ch.is_static else temporal).setdefault(ch.entity_path, set()).update(cols)
    for entity, cols in temporal.items():
        assert not (cols & static.get(entity, set())), entity


def test_the_tip_path_of_a_stroke_is_the_logged_tips_and_flushes_follow_the_batch_not_the_reversals(tmp_path,
                                                                                                       monkeypatch):
    """Each flush adds chunks to the file's index, which Rerun keeps in memory until the file is closed: a flush
    at every reversal (68 a second on the robot) grew the memory of a long recording without bound.  Flushes
    now come every ``batch`` logged rows; a stroke's tip path still holds every logged tip of that stroke."""
    import dataclasses

    from flapsim import scenario
    from flapsim.hover import sim
    from flapsim.viz import recorder as R

    flushes = []
    orig = R.RerunRecorder.flush
    monkeypatch.setattr(R.RerunRecorder, "flush", lambda self, final=False: (flushes.append(self._rows),
                                                                              orig(self, final))[1])
    path = tmp_path / "hover.rrd"
    sc = dataclasses.replace(scenario.load("hover"), seconds=0.3)  # 3000 steps, 20 reversals, every step logged
    sim.run(sc, rrd=path)
    assert len([n for n in flushes if n]) <= 3000 // 1024 + 2
    temporal, _ = read(path)
    t_tip, tips = temporal["/world/tip/left"]
    t_path, paths = temporal["/world/tip_path/left"]
    assert len(t_path) >= 15  # one path per finished stroke
    # a middle stroke's path: exactly the tips logged between its two reversals (and the one before, joining it)
    order = np.argsort(t_path)
    t0, t1 = t_path[order[5]], t_path[order[6]]
    drawn = np.array(paths["LineStrips3D:strips"][order[6]][0])
    logged = np.array([p[0] for tt, p in sorted(zip(t_tip, tips["Points3D:positions"])) if t0 <= tt < t1])
    assert len(drawn) == len(logged) + 1 or len(drawn) == len(logged)
    np.testing.assert_allclose(drawn[-len(logged):], logged, rtol=1e-5, atol=1e-7)


def test_every_row_carries_a_wingbeat_timeline_that_counts_the_reversals_in_pairs(recorded):
    """Beside sim_time each row has a ``wingbeat`` sequence: the wingbeats completed since the start, counted
    as pairs of stroke reversals.  Against the reversals the recording itself marks (the wake is redrawn at
    each one that has a wake): the count never falls and steps up by one at every second reversal."""
    from rerun.chunk import RrdReader

    path, run, (temporal, _) = recorded
    t_all, b_all = [], []
    for ch in RrdReader(str(path)).stream():
        if ch.entity_path == "/plots/robofly/lift" and not ch.is_static:
            rb = ch.to_record_batch()
            assert "wingbeat" in ch.timeline_names
            t_all.append(np.asarray(rb.column("sim_time").cast("int64").to_numpy(), dtype=float) * 1e-9)
            b_all.append(np.asarray(rb.column("wingbeat").to_numpy(), dtype=np.int64))
    t, b = np.concatenate(t_all), np.concatenate(b_all)
    order = np.argsort(t)
    t, b = t[order], b[order]
    assert b[0] == 0 and np.all(np.diff(b) >= 0) and np.all(np.diff(b) <= 1)
    redraws = np.sort(temporal["/world/wake/robofly"][0])
    steps_up = t[1:][np.diff(b) == 1]
    # Robofly starts mid-stroke: every reversal has a wake, and the count steps up at every second one
    assert len(redraws) >= 2
    np.testing.assert_allclose(steps_up, redraws[1::2], atol=1e-9)


def test_force_arrows_are_scaled_on_the_median_and_clipped_at_the_reversal_spikes(tmp_path):
    """The default scale draws the median total force 0.4 wing lengths long (rounded down to 1, 2, 5 steps: so
    between 0.2 and 0.4 R), and no arrow is longer than ARROW_CLIP wing lengths (clipped in its direction)."""
    import dataclasses

    from flapsim import scenario
    from flapsim.hover import sim
    from flapsim.viz import recorder as rec_mod

    path = tmp_path / "hover.rrd"
    sc = dataclasses.replace(scenario.load("hover"), seconds=0.3, rrd_every=1)
    sim.run(sc, rrd=path)
    temporal, _ = read(path)
    t, rows = temporal["/world/forces/left/total"]
    v = np.array([r[0] for r in rows["Arrows3D:vectors"]], dtype=float)
    L = np.linalg.norm(v, axis=1)
    R = 0.07  # the robot's wing length, m
    assert np.max(L) <= rec_mod.ARROW_CLIP * R * (1 + 1e-6)
    assert 0.2 * R * 0.9 < np.median(L) < 0.4 * R * 1.1, np.median(L)
    assert np.mean(L > 0.005) > 0.9  # (scaled on the 95th percentile, three quarters were under 3 mm)
    np.testing.assert_allclose(rec_mod._clipped(np.array([[3.0, 4.0, 0.0], [0.3, 0.4, 0.0]]), 1.0),
                               [[0.6, 0.8, 0.0], [0.3, 0.4, 0.0]])


def test_a_long_recording_goes_on_in_segment_files_each_complete_and_none_losing_a_row(tmp_path):
    """Rerun's file sink indexes every chunk until the file is closed; segments bound that index (issue 14).
    Every segment must be a whole file (footer: it reads back without the no-footer warning) with the scene and
    metadata, of the same recording, and together they hold every logged row once, in order."""
    from rerun.chunk import RrdReader

    from flapsim.viz import RerunRecorder

    path = tmp_path / "long.rrd"
    stale = tmp_path / "long-004.rrd"  # an earlier, longer recording's last segment
    stale.write_bytes(b"old")
    keep = tmp_path / "long-notes.rrd"  # not a segment name: left alone
    keep.write_bytes(b"mine")
    mine = tmp_path / "long-2024.rrd"  # the user's own file, named like a segment: warned about, never removed
    mine.write_bytes(b"mine")
    m, d, aero = _robofly()
    with pytest.warns(UserWarning, match="long-004.rrd.*long-2024.rrd|long-2024.rrd.*long-004.rrd"):
        rec = RerunRecorder(path, aero, batch=100, segment_rows=250)
    with rec:
        for _ in _driven(m, d, aero, 1000):
            pass
    # 250 rows a file, ended at the first flush (every 100 rows) past it: 300, 300, 300, 100
    assert rec.paths == [path] + [tmp_path / f"long-{k:03d}.rrd" for k in (2, 3, 4)]
    assert keep.read_bytes() == b"mine" and mine.read_bytes() == b"mine"
    times, ids = [], set()
    for p in rec.paths:
        reader = RrdReader(str(p))
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a file without its footer warns
            chunks = list(reader.stream())
        ids |= {(r.application_id, r.recording_id) for r in reader.recordings()}
        assert bool(reader.blueprints()) == (p == path), p.name  # the layout once (a blueprint per file leaks)
        static = {ch.entity_path for ch in chunks if ch.is_static}
        assert "/info" in static and any(e.startswith("/world/bodies/") for e in static), p.name
        times.append(read(p)[0]["/plots/robofly/lift"][0])
    assert [len(t) for t in times] == [300, 300, 300, 100]
    assert np.all(np.diff(np.concatenate(times)) > 0)  # in order, none twice
    assert len(ids) == 1  # one recording: the viewer shows the files as one


def test_segment_rows_must_be_a_positive_integer(tmp_path):
    from flapsim.viz import RerunRecorder

    m, d, aero = _robofly()
    for bad in (0, -5, 2.5, True):
        with pytest.raises(ValueError, match="segment_rows"):
            RerunRecorder(tmp_path / "x.rrd", aero, segment_rows=bad)


def test_a_robofly_recording_holds_its_phase_averaged_cycle_on_a_timeline_of_its_own(recorded):
    """The paper's plot in Rerun: one cycle, phase-averaged, per component and in total, on `cycle_time`."""
    from rerun.chunk import RrdReader

    path, run, _ = recorded
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chunks = [ch for ch in RrdReader(str(path)).stream()
                  if ch.entity_path == "/plots/cycle/lift" and not ch.is_static]
    (ch,) = chunks
    rb = ch.to_record_batch()
    assert ch.timeline_names == ["cycle_time"]
    t = np.asarray(rb.column("cycle_time").cast("int64").to_numpy()) * 1e-9
    rows = np.array(rb.column("Scalars:scalars").to_pylist())
    x, mean, *_ = run.phase_average(run.lift)
    np.testing.assert_allclose(t, x / robofly.FREQUENCY_HZ, atol=1e-9)
    np.testing.assert_allclose(rows[:, -1], mean, rtol=1e-12)  # the total, last of the series


def test_the_vehicle_panels_legends_sit_at_the_settled_end(tmp_path):
    """The caller's extra panels (the vehicle's position, error, attitude, command) put their legend top right,
    over the settled end of the run; the wings' own plots keep Rerun's default place."""
    import rerun.blueprint as rrb

    from flapsim.viz import RerunRecorder
    from flapsim.viz.recorder import EXTRA_LEGEND

    m, d, aero = _robofly()
    rec = RerunRecorder(tmp_path / "x.rrd", aero, batch=100, extra_views={"position (m)": ["position_m"]})
    try:
        views = []

        def walk(node):
            if isinstance(node, rrb.TimeSeriesView):
                views.append(node)
            for child in getattr(node, "contents", None) or []:
                if not isinstance(child, str):
                    walk(child)

        walk(rec._blueprint(rrb).root_container)
    finally:
        rec.close()
    extra = [v for v in views if v.origin == "/plots/extra"]
    others = [v for v in views if v.origin != "/plots/extra"]
    assert len(extra) == 1 and others
    corner = getattr(rrb.Corner2D, EXTRA_LEGEND).value
    assert extra[0].properties["PlotLegend"].corner.as_arrow_array().to_pylist() == [corner]
    assert all("PlotLegend" not in v.properties for v in others)
