"""Rerun recordings of flapsim runs, logged in columns.

:class:`RerunRecorder` watches an :class:`~flapsim.coupling.Aerodynamics`
(it is called after every accepted step, whichever way in drives the
simulation) and writes an ``.rrd`` file that shows:

* ``world/bodies/*``: every body with its MJCF geoms, and each wing's declared
  planform as a mesh, moving with the simulation;
* ``world/forces/<wing>/<component>``: an arrow per load component and the
  total, drawn at the point where it acts; per-strip arrows as an option;
* ``world/tip/<wing>`` the wing tip, ``world/tip_path/<wing>`` its path over
  the last stroke; ``world/wake/<wing>``: the secondary-wake filaments at two
  radii, redrawn at each reversal (they move down by u_i T/2 each time);
* ``plots/<wing>/lift``, ``plots/<wing>/drag``: every component and the total,
  N; ``plots/<wing>/angles`` (deg), ``plots/<wing>/wake/downwash`` (m/s), ``.../distance`` (since the
  reversal, semichords), ``.../strokes`` (count), each its own plot; ``plots/<name>`` for anything the caller adds;
* a default blueprint: the 3D view beside the plots, on the ``sim_time`` timeline;
* ``info`` (model, scenario, flapsim version) and, at the end, the summary.

Values are buffered in numpy arrays and sent with ``send_columns`` every
``batch`` (default 1024) logged steps, followed by a flush (not at every stroke reversal: each flush adds chunks to the
file's index, which Rerun keeps in memory until the file is closed): a run that fails or is killed
leaves a readable file with everything up to the last flush.  Rerun is
imported only when a recorder is made.

Memory stays bounded however long the run: Rerun's file sink keeps an index of every chunk it has written (the
manifest of the file's footer) until the file is closed, about 1 KB a chunk, 0.7 MiB per 100,000 steps of the
robot's default recording.  So a recording is written in segments of at most ``segment_rows`` logged steps each:
``hover.rrd``, then ``hover-002.rrd``, ``hover-003.rrd``, ... (:attr:`RerunRecorder.paths`), each a complete file
(footer, scene and metadata; the first also the layout) of the same recording; the viewer shows them as one when they are opened
together (``rerun out/hover*.rrd``), and ``rerun rrd merge`` joins them into one file.  Files already named as
segments of the path (``<stem>-NNN.rrd``, an earlier, longer recording's) are left alone, with a warning; a segment
this recording writes replaces the file of its name.
"""

from __future__ import annotations

import json
import math
import re
import time
from pathlib import Path

import mujoco
import numpy as np

from .. import __version__
from ..aero import COMPONENT_NAMES

#: Points of the body's and the setpoint's path drawn (and kept) at a time, and how often it is redrawn (s).
PATH_POINTS = 1000
PATH_EVERY_S = 0.5

__all__ = ["RerunRecorder"]

SERIES = COMPONENT_NAMES + ("total",)
#: Colours of the k-th series of a plot that is not a load component (angles, wake states, extras): each series
#: has its own, given explicitly, so that the legend's colour is the trace's.
PALETTE = ((31, 119, 180), (214, 39, 40), (44, 160, 44), (148, 103, 189), (255, 127, 14), (23, 190, 207))
COLORS = {
    "quasi_steady": (31, 119, 180), "polhamus": (255, 127, 14), "wagner": (44, 160, 44), "kussner": (214, 39, 40),
    "added_mass_dirichlet": (148, 103, 189), "added_mass_kutta": (140, 86, 75), "total": (20, 20, 20),
}


#: Where the legend of a caller's extra panel sits (``rerun.blueprint.Corner2D``): a vehicle's short panels
#: (position, error, attitude, command) change most at the start of a run and settle after, so the legend
#: covers the settled end (at Rerun's default place, the left, it hid the climb and the recovery).
EXTRA_LEGEND = "RightTop"

#: The wake states plotted per wing (``plots/<wing>/wake/<state>``), each in its own unit.
WAKE_STATES = (("downwash", "downwash u_i (m/s)"), ("distance", "distance since reversal s (semichords)"),
               ("strokes", "strokes shed (count)"))

#: The longest force arrow drawn, in wing lengths (longer ones are drawn at this length; see force_scale).
ARROW_CLIP = 1.5

#: Logged steps per file of a recording, by default (:class:`RerunRecorder`'s ``segment_rows``): Rerun's index of
#: the file then holds at most about 200 flushes' chunks, some 13 MiB; the robot's default recording (every 10th
#: step of 0.1 ms) starts a new file every 200 s of flight.
SEGMENT_ROWS = 200_000


def _clipped(v: np.ndarray, longest: float) -> np.ndarray:
    """Vectors ``v`` (n, 3) with those longer than ``longest`` shortened to it, in their direction."""
    L = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(L > longest, v * (longest / np.where(L > 0, L, 1.0)), v)


def _quat_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    return q_wxyz[..., [1, 2, 3, 0]]


class RerunRecorder:
    """Record a flapsim run to a Rerun file.

    Parameters
    ----------
    path : str or Path
        The ``.rrd`` file to write (its folder is created).
    aero : flapsim.coupling.Aerodynamics
        The coupling to watch; the recorder registers itself as its observer.
    model_file : str, optional
        Shown in the metadata.
    scenario : dict, optional
        Anything describing the run (JSON-able), shown in the metadata.
    every : int
        Log every ``every``-th accepted step (>= 1); steps with a stroke
        reversal are always logged.
    strip_arrows : bool
        Also draw one arrow per strip (the total load of that strip).
    batch : int
        Logged steps per send and flush (>= 1).
    force_scale : float, optional
        Arrow length per newton, m/N.  Default: chosen from the first batch so that its median total force is
        drawn 0.4 wing lengths long (1, 2, 5 steps).  An arrow longer than :data:`ARROW_CLIP` wing lengths (the
        added-mass spikes at the stroke reversals) is drawn at that length, in its direction; the plots carry
        the true values.
    cycle_views : tuple of str
        The :meth:`log_cycle` plots the default layout shows, ``"lift"`` and/or ``"drag"``: each in a tab beside
        the wings' own plot of it.
    segment_rows : int or None
        Logged steps per file (default :data:`SEGMENT_ROWS`; a file ends at the first flush past it): past it the recording
        goes on in the next segment file (``<stem>-002.rrd``, ...), so that Rerun's per-file chunk index, and with
        it the memory, stays bounded.  None: one file, whatever its length.
    extra_views : dict of str to list of str, optional
        Panels for the :meth:`log_scalars` series: title -> the series' names, one unit per panel (the hover
        runner's: position and setpoint, position error, attitude, command).  Default: all of them in one
        panel with the wing angles.
    """

    def __init__(self, path, aero, *, model_file: str | None = None, scenario: dict | None = None, every: int = 1,
                 strip_arrows: bool = False, batch: int = 1024, force_scale: float | None = None,
                 extra_views: dict | None = None, segment_rows: int | None = SEGMENT_ROWS,
                 cycle_views: tuple = (),
                 application_id: str = "flapsim"):
        import rerun as rr
        import rerun.blueprint as rrb

        if isinstance(every, bool) or int(every) != every or every < 1:
            raise ValueError(f"every must be an integer >= 1 (log every N-th step), got {every!r}")
        if isinstance(batch, bool) or int(batch) != batch or batch < 1:
            raise ValueError(f"batch must be an integer >= 1, got {batch!r}")
        if segment_rows is not None and (isinstance(segment_rows, bool) or int(segment_rows) != segment_rows
                                         or segment_rows < 1):
            raise ValueError(f"segment_rows must be an integer >= 1 (logged steps per file), got {segment_rows!r}")
        if force_scale is not None and not (math.isfinite(force_scale) and force_scale > 0):
            raise ValueError(f"force_scale must be a positive length per force, m/N, got {force_scale!r}")
        self.rr = rr
        self.aero = aero
        self.model = aero.model
        self._span = max(w.decl.wing.R for w in aero.wings)  # the longest wing, m: the arrows' and camera's scale
        self.extra_views = dict(extra_views or {})
        self.cycle_views = tuple(cycle_views)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        #: Every file of this recording, in order: :attr:`path`, then the segments it went on in.
        self.paths = [self.path]
        self.segment_rows = None if segment_rows is None else int(segment_rows)
        named = re.compile(rf"{re.escape(self.path.stem)}-[0-9]{{3,}}{re.escape(self.path.suffix)}")  # a segment's
        stale = sorted(str(f) for f in self.path.parent.iterdir() if named.fullmatch(f.name)) \
            if self.path.parent.is_dir() else []
        if stale:  # (not removed: they may be the user's own files; a segment this recording writes replaces one)
            import warnings

            warnings.warn(f"{', '.join(stale)}: named as segments of {self.path} but not (yet) written by this "
                          f"recording; move them away before opening {self.path.stem}*{self.path.suffix} together",
                          stacklevel=2)
        self.every = int(every)
        self.batch = int(batch)
        self.strip_arrows = bool(strip_arrows)
        self.force_scale = force_scale
        self._wall = 0.0  # seconds spent logging steps and flushing
        self.setup_s = 0.0  # seconds spent starting the recording (import, static scene)
        self._count = 0  # accepted steps seen
        #: The simulation time that the recording's ``sim_time`` counts from, s (0: the simulation's own clock; a
        #: run that starts later, as the robot's from its orbit, sets its start here).
        self.time_origin = 0.0
        self._reversals = 0  # the first wing's stroke reversals seen: the wingbeat timeline counts them in pairs
        self._rows = 0  # rows buffered
        self._tip_from = 0  # buffered rows whose tips were drawn with the last reversal's stroke
        self._rev: dict = {}  # entity -> [(time, strips, colors)] of the reversals since the last flush
        self._logged = 0
        self._closed = False
        self._extra: dict[str, list] = {}
        self._points: dict[str, list] = {}
        self._paths: dict[str, list] = {}
        self._path_logged: dict[str, float] = {}
        self._extra_names: dict[str, tuple] = {}

        t0 = time.perf_counter()
        self.rec = rr.RecordingStream(application_id)
        m = self.model
        self._bodies = [b for b in range(1, m.nbody) if self._has_visual(b) or b in {w.body for w in aero.wings}]
        self._body_path = {b: f"world/bodies/{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or b}"
                           for b in self._bodies}
        info = {"flapsim": __version__, "model_file": model_file, "wings": aero.wing_names,
                "rho_kg_m3": aero.rho, "timestep_s": float(m.opt.timestep), "log_every": self.every,
                "scenario": scenario or {}}
        self._info, self._summary = info, None
        self._open(self.path)
        self._alloc()
        self._tip_local = {w.name: w.decl.origin + w.decl.wing.R * w.e_s for w in aero.wings}
        aero.add_observer(self._on_step)
        self.setup_s = time.perf_counter() - t0

    # -- set-up ---------------------------------------------------------------
    def _open(self, path: Path) -> None:
        """Write from now on to ``path`` (the previous file, if any, is closed with its footer), starting it
        with what every file of the recording holds: the static scene and the metadata.  The first file also
        holds the blueprint (the layout of the files opened together; Rerun 0.41 keeps some 0.6 MiB for every
        blueprint it saves until the process ends, so the later segments go without: bounded memory)."""
        import rerun.blueprint as rrb

        self.rec.save(str(path), default_blueprint=self._blueprint(rrb) if path == self.path else None)
        self._static_scene()
        self._log_info()
        self.rec.send_property("flapsim", self.rr.AnyValues(**{k: json.dumps(v, default=str)
                                                             for k, v in self._info.items()}))
        self._segment_logged = 0  # logged steps flushed into this file

    def _next_segment(self) -> None:
        k = len(self.paths) + 1
        path = self.path.with_name(f"{self.path.stem}-{k:03d}{self.path.suffix}")
        self.paths.append(path)
        self._open(path)

    def _log_info(self) -> None:
        self.rec.log("info", self.rr.TextDocument(self._info_text(), media_type=self.rr.MediaType.MARKDOWN),
                     static=True)

    def _has_visual(self, b) -> bool:
        m = self.model
        return any(int(m.geom_bodyid[g]) == b and int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_PLANE)
                   for g in range(m.ngeom))

    def _blueprint(self, rrb):
        plots = []
        for w in self.aero.wings:
            for kind, title in (("lift", "lift (N)"), ("drag", "drag, opposing motion (N)")):
                view = rrb.TimeSeriesView(origin=f"/plots/{w.name}/{kind}", name=f"{w.name}: {title}")
                if kind in self.cycle_views:  # beside it, one cycle phase-averaged (on its own timeline, cycle_time)
                    view = rrb.Tabs(view, rrb.TimeSeriesView(origin=f"/plots/cycle/{kind}",
                                                             name=f"one cycle, phase-averaged: {title} "
                                                                  "(timeline cycle_time)"))
                plots.append(view)
        names = [w.name for w in self.aero.wings]
        # the wake's states, one unit to a plot, in tabs of one panel per wing (after the angles, below)
        wakes = [rrb.Tabs(*[rrb.TimeSeriesView(origin=f"/plots/{w.name}/wake/{state}", name=f"{w.name}: {label}")
                            for state, label in WAKE_STATES], name=f"{w.name}: wake states")
                 for w in self.aero.wings]
        vehicle = []
        if self.extra_views:  # the caller's extras in panels of their own, one unit each, in a column of their own
            plots.append(rrb.TimeSeriesView(origin="/plots", contents=[f"/plots/{n}/angles" for n in names],
                                            name="wing angles (deg)"))
            for title, extras in self.extra_views.items():
                vehicle.append(rrb.TimeSeriesView(origin="/plots/extra", name=title,
                                                  contents=[f"/plots/extra/{e}" for e in extras],
                                                  plot_legend=rrb.PlotLegend(corner=getattr(rrb.Corner2D,
                                                                                            EXTRA_LEGEND))))
        else:
            plots.append(rrb.TimeSeriesView(origin="/plots", contents=[f"/plots/{n}/angles" for n in names]
                                            + ["/plots/extra/**"], name="angles (deg) and commands"))
        plots += wakes
        # look at the wings from a quarter of the way round, about 3 wing lengths away
        m, d = self.model, mujoco.MjData(self.model)
        mujoco.mj_kinematics(m, d)
        w0 = self.aero.wings[0]
        target = d.xpos[w0.body] + d.xmat[w0.body].reshape(3, 3) @ w0.decl.origin
        span = max(self._span, 0.15)  # small vehicles: stand back far enough
        eye = rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=target + span * np.array([1.3, -1.6, 1.0]),
                                look_target=target - np.array([0.0, 0.0, 0.3 * span]), eye_up=[0.0, 0.0, 1.0],
                                tracking_entity=self._tracked())
        scene = rrb.Vertical(rrb.Spatial3DView(origin="/world", name="vehicle and forces", eye_controls=eye),
                             rrb.TextDocumentView(origin="/info", contents="/info", name="run"), row_shares=[4, 1])
        if vehicle:  # a flying vehicle: its own plots stacked, and the wings' (34 Hz traces) full height, in tabs
            body = rrb.Horizontal(scene, rrb.Vertical(*vehicle), rrb.Tabs(*plots), column_shares=[2, 1.6, 1.6])
        else:
            body = rrb.Horizontal(scene, rrb.Vertical(*plots), column_shares=[3, 2])
        return rrb.Blueprint(
            body,
            rrb.TimePanel(timeline="sim_time"),
            collapse_panels=True,
        )

    def _tracked(self):
        """The entity the 3D camera follows: the body with a free joint, if any (a flying vehicle)."""
        m = self.model
        for j in range(m.njnt):
            if int(m.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE):
                b = int(m.jnt_bodyid[j])
                return f"/world/bodies/{mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or b}"
        return None

    def _info_text(self) -> str:
        parts = ["```json\n" + json.dumps(self._info, indent=2, default=str) + "\n```"]
        if self.force_scale is not None:
            span = self._span
            parts.append(f"Force arrows: {self.force_scale:g} m per N, drawn at most {ARROW_CLIP:g} wing lengths "
                         f"({ARROW_CLIP * span:.3g} m) long (the plots carry the true values).")
        if self._summary:
            parts.append("Summary:\n```json\n" + json.dumps(self._summary, indent=2, default=str) + "\n```")
        return "\n\n".join(parts)

    def _static_scene(self) -> None:
        rr, m = self.rr, self.model
        G = mujoco.mjtGeom
        wing_bodies = {w.body for w in self.aero.wings}
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            if b not in self._body_path:
                continue
            kind = int(m.geom_type[g])
            if b in wing_bodies and kind == int(G.mjGEOM_MESH):
                continue  # the declared planform is drawn instead
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
            path = f"{self._body_path[b]}/geoms/{name}"
            size, color = m.geom_size[g], (np.asarray(m.geom_rgba[g]) * 255).astype(np.uint8)
            self.rec.log(path, rr.Transform3D(translation=m.geom_pos[g], quaternion=_quat_xyzw(m.geom_quat[g])),
                         static=True)
            if kind == int(G.mjGEOM_BOX):
                arch = rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
            elif kind in (int(G.mjGEOM_SPHERE), int(G.mjGEOM_ELLIPSOID)):
                hs = [size[0]] * 3 if kind == int(G.mjGEOM_SPHERE) else size
                arch = rr.Ellipsoids3D(half_sizes=[hs], colors=[color], fill_mode="solid")
            elif kind == int(G.mjGEOM_CYLINDER):
                arch = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode="solid")
            elif kind == int(G.mjGEOM_CAPSULE):
                arch = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]],
                                     colors=[color], fill_mode="solid")
            elif kind == int(G.mjGEOM_MESH):
                mid = int(m.geom_dataid[g])
                va, vn = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
                fa, fn = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
                arch = rr.Mesh3D(vertex_positions=m.mesh_vert[va:va + vn], triangle_indices=m.mesh_face[fa:fa + fn],
                                 albedo_factor=color)
            else:
                continue
            self.rec.log(path, arch, static=True)
        for w in self.aero.wings:
            pf = w.decl.wing.planform
            r = np.linspace(max(pf.r_root, w.decl.wing.r_active * 0 + pf.r_root), pf.R, 40)
            le, te = np.asarray(pf.x_le(r)), np.asarray(pf.x_te(r))
            pts = np.concatenate([w.decl.origin + r[:, None] * w.e_s + le[:, None] * w.e_c,
                                  w.decl.origin + r[:, None] * w.e_s + te[:, None] * w.e_c])
            n = r.size
            tri = []
            for i in range(n - 1):
                tri += [[i, i + 1, n + i], [i + 1, n + i + 1, n + i]]
            self.rec.log(f"{self._body_path[w.body]}/planform",
                         rr.Mesh3D(vertex_positions=pts, triangle_indices=np.array(tri, dtype=np.uint32),
                                   albedo_factor=[225, 205, 130, 200]), static=True)
            inactive = w.decl.wing.r_active
            if inactive > pf.r_root:
                self.rec.log(f"{self._body_path[w.body]}/inactive_root",
                             rr.LineStrips3D([[w.decl.origin + inactive * w.e_s + 1.2 * np.min(le) * w.e_c,
                                               w.decl.origin + inactive * w.e_s + 1.2 * np.max(te) * w.e_c]],
                                             colors=[[90, 90, 90]]), static=True)
            for kind, names in (("lift", SERIES), ("drag", SERIES)):
                self.rec.log(f"plots/{w.name}/{kind}", rr.SeriesLines(names=list(names),
                                                                     colors=[COLORS[c] for c in names]), static=True)
            self.rec.log(f"plots/{w.name}/angles", rr.SeriesLines(names=["theta", "psi", "beta"],
                                                                  colors=list(PALETTE[:3])), static=True)
            for (state, label), color in zip(WAKE_STATES, PALETTE[3:6]):  # one unit to a plot
                self.rec.log(f"plots/{w.name}/wake/{state}", rr.SeriesLines(names=[label], colors=[color]),
                             static=True)
            radius = 0.012 * w.decl.wing.R
            for comp in SERIES:
                # colours and radii only: static data would shadow the per-step vectors of the same component
                self.rec.log(f"world/forces/{w.name}/{comp}",
                             rr.Arrows3D.from_fields(colors=[COLORS[comp]],
                                                     radii=[radius * (1.6 if comp == "total" else 1.0)]), static=True)

    def _alloc(self) -> None:
        B, nb = self.batch, len(self._bodies)
        nc = len(COMPONENT_NAMES)
        self._t = np.empty(B)
        self._b = np.empty(B, dtype=np.int64)  # the wingbeat (its number since the start) of each row
        self._pose = np.empty((B, nb, 7))
        # raw per-wing rows: loads, frame vectors, strip points, angles and wake scalars
        self._raw = []
        for w in self.aero.wings:
            n = w.decl.wing.n_strips
            self._raw.append({
                "arr": np.empty((B, nc + 1, 3, n)),  # components + total: F_N, F_P, M per strip
                "frame": np.empty((B, 6, 3)),  # normal, chord, up, stroke_dir, force, tip
                "pts": np.empty((B, n, 3)),
                "dir": np.empty(B),
                "ang": np.empty((B, 3)),
                "wake": np.empty((B, 3)),
            })
        self._tips = {w.name: [] for w in self.aero.wings}  # tip positions since the last reversal
        self._raw_rows = [(r["arr"], r["frame"], r["pts"], r["dir"], r["ang"], r["wake"]) for r in self._raw]
        self._bodies_idx = np.array(self._bodies, dtype=int)
        self._xyzw = np.array([1, 2, 3, 0])
        self._data_views = None
        self._pending_points: dict = {}
        self._pending_extra: dict = {}

    # -- per step ---------------------------------------------------------------
    def log_scalars(self, name: str, values, names=None) -> None:
        """Add values (floats) for ``plots/extra/<name>`` at the current step (call before the step is logged)."""
        v = np.atleast_1d(np.asarray(values, dtype=float))
        if name not in self._extra_names:
            self._extra_names[name] = tuple(names) if names is not None else tuple(str(i) for i in range(v.size))
            n = len(self._extra_names[name])
            self.rec.log(f"plots/extra/{name}", self.rr.SeriesLines(
                names=list(self._extra_names[name]), colors=[PALETTE[k % len(PALETTE)] for k in range(n)]),
                static=True)
            self._extra[name] = []  # (time, values) of the rows it was logged at
        self._pending_extra[name] = v

    def log_cycle(self, name: str, t_in_cycle, series: dict) -> None:
        """One cycle of ``series`` (name -> values, one per time), drawn under ``plots/cycle/<name>`` on a timeline
        of its own, ``cycle_time``: the time within the cycle, s (a phase average: RoboflyRun.phase_average).
        The default layout has a tab for it; the viewer shows it on that timeline."""
        rr = self.rr
        names = list(series)
        self.rec.log(f"plots/cycle/{name}", rr.SeriesLines(
            names=names, colors=[COLORS.get(n, PALETTE[k % len(PALETTE)]) for k, n in enumerate(names)]), static=True)
        values = np.stack([np.asarray(series[n], dtype=float) for n in names], axis=1)
        self.rec.send_columns(f"plots/cycle/{name}", [rr.TimeColumn("cycle_time", duration=np.asarray(t_in_cycle))],
                              rr.Scalars.columns(scalars=values))

    def log_point(self, name: str, position) -> None:
        """A 3D point for ``world/<name>`` at the current step (the body, a setpoint); its path is drawn too."""
        self._pending_points[name] = np.asarray(position, dtype=float).copy()

    def _on_step(self, aero, data) -> None:
        t0 = time.perf_counter()
        try:
            self._count += 1
            if aero.wings and aero.wings[0].out.reversal:
                self._reversals += 1
            reversal = any(w.out.reversal for w in aero.wings)
            if reversal:
                self._reversal(data)
            if reversal or (self._count - 1) % self.every == 0:
                self._row(data)
                if self._rows == self.batch:
                    self.flush()
        finally:
            self._wall += time.perf_counter() - t0

    def _row(self, data) -> None:
        """Copy this step's raw values into the buffers (the arithmetic waits for :meth:`flush`)."""
        i = self._rows
        self._t[i] = data.time - self.time_origin
        self._b[i] = self.wingbeat
        views = self._data_views
        if views is None or views[0] is not data:  # MjData's arrays never move: wrap them once
            views = self._data_views = (data, data.xpos, data.xquat)
        _, xpos, xquat = views
        b = self._bodies_idx
        self._pose[i, :, :3] = xpos[b]
        self._pose[i, :, 3:] = xquat[b][:, self._xyzw]
        for w, raw in zip(self.aero.wings, self._raw_rows, strict=True):
            arr_buf, frame, pts, dirs, ang, wake = raw
            o = w.out  # its buffers, read without the copies its public attributes make
            arr, total = o._arrays
            arr_buf[i, :-1] = arr
            arr_buf[i, -1] = total
            fr = frame[i]
            v = o._vec  # normal, chord, span, up, stroke direction
            fr[:2] = v[:2]
            fr[2:4] = v[3:5]
            fr[4] = o._wrench[:3]  # the tip (row 5) is computed in flush from the body pose
            pts[i] = o._P
            st = w.state
            dirs[i] = st.direction or 1
            ang[i] = o._ang
            wake[i] = (st.downwash, st.s[w.aero._ref], st.strokes)
        if self._pending_points:
            for name, p in self._pending_points.items():
                self._points.setdefault(name, []).append((self._t[i], self._b[i], p))
            self._pending_points = {}
        if self._pending_extra:
            # only at the rows they were logged at (a controller's twice a wingbeat): rows of NaN in between
            # broke their lines into dots
            for name, v in self._pending_extra.items():
                self._extra[name].append((self._t[i], self._b[i], v))
            self._pending_extra = {}
        self._rows += 1
        self._logged += 1

    def _tips_of(self, k: int, n: int) -> np.ndarray:
        """World positions of wing ``k``'s tip for the first ``n`` rows, from its body's logged pose."""
        w = self.aero.wings[k]
        j = self._bodies.index(w.body)
        pos, q = self._pose[:n, j, :3], self._pose[:n, j, 3:]  # quaternion x y z w
        x, y, z, s = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
        t = self._tip_local[w.name]
        R = np.stack([
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * s), 2 * (x * z + y * s)], axis=-1),
            np.stack([2 * (x * y + z * s), 1 - 2 * (x * x + z * z), 2 * (y * z - x * s)], axis=-1),
            np.stack([2 * (x * z - y * s), 2 * (y * z + x * s), 1 - 2 * (x * x + y * y)], axis=-1),
        ], axis=1)
        return pos + R @ t

    def _reversal(self, data) -> None:
        """Redraw the filaments (they have just dropped) and the finished stroke's tip path."""
        # the finished stroke's tips: those flushed since the last reversal and those still buffered (computed
        # here, sent with their rows at the next flush: a flush at every reversal, 68 a second on the robot,
        # made so many chunks that the file's index, kept in memory until it is closed, grew without bound)
        n = self._rows
        t_rec = float(data.time) - self.time_origin
        self._set_time(t_rec, self.wingbeat)
        for k, w in enumerate(self.aero.wings):
            pending = self._tips_of(k, n)[self._tip_from:] if n > self._tip_from else np.zeros((0, 3))
            tips = self._tips[w.name] + [pending]
            path = np.concatenate(tips)
            if len(path) > 1:
                self._strips(f"world/tip_path/{w.name}", t_rec, [path], [[60, 60, 200]])
            self._tips[w.name] = [path[-1:]] if len(path) else []
            wake = w.state.wake
            if not wake.count:
                continue
            wing = w.decl.wing
            Ru = data.xmat[w.up_body].reshape(3, 3)
            up, e_ref = Ru @ w.decl.up, Ru @ w.e_ref
            side = np.cross(up, e_ref)
            O = data.xpos[w.body] + data.xmat[w.body].reshape(3, 3) @ w.decl.origin
            strips, colors = [], []
            for j in (wing.n_strips // 2, (3 * wing.n_strips) // 4):
                r = wing.r[j]
                for f in range(wake.count):
                    X, Z = wake.x[f, :, j], float(wake.z[f, 0, j])
                    order = np.argsort(X)
                    th = X[order] / r
                    pts = O + r * (np.cos(th)[:, None] * e_ref + np.sin(th)[:, None] * side) + Z * up
                    strips.append(pts)
                    colors.append([200, 60, 60] if wake.gamma[f, :, j].sum() > 0 else [60, 120, 200])
            self._strips(f"world/wake/{w.name}", t_rec, strips, colors)
        self._tip_from = n

    def _strips(self, entity: str, t: float, strips: list, colors: list) -> None:
        """Keep one reversal's line strips for ``entity``; :meth:`flush` sends every reversal's in one chunk (a
        chunk per reversal and entity made most of the file's index, which Rerun keeps in memory)."""
        self._rev.setdefault(entity, []).append((t, self.wingbeat, [np.asarray(p, dtype=np.float32) for p in strips],
                                                 [list(c) for c in colors]))

    @property
    def wingbeat(self) -> int:
        """Wingbeats completed since the recording started (the first wing's stroke reversals, in pairs): the
        ``wingbeat`` timeline, beside ``sim_time``."""
        return self._reversals // 2

    def _columns(self, t, beats) -> list:
        """The two time columns of rows at times ``t`` (s) in wingbeats ``beats``."""
        rr = self.rr
        return [rr.TimeColumn("sim_time", duration=np.asarray(t, dtype=float)),
                rr.TimeColumn("wingbeat", sequence=np.asarray(beats, dtype=np.int64))]

    def _set_time(self, t: float, beat: int) -> None:
        self.rec.set_time("sim_time", duration=t)
        self.rec.set_time("wingbeat", sequence=int(beat))

    def flush(self, final: bool = False) -> None:
        """Send the buffered rows and flush them to the file (``final``: the paths are drawn whatever their age)."""
        if self._closed:
            return
        rr = self.rr
        t0 = time.perf_counter()
        for entity, rows in self._rev.items():  # the reversals' line strips, one chunk per entity
            if rows:
                strips = [p for _, _, ps, _ in rows for p in ps]
                colors = [c for _, _, _, cs in rows for c in cs]
                self.rec.send_columns(entity, self._columns([r[0] for r in rows], [r[1] for r in rows]),
                                      rr.LineStrips3D.columns(strips=strips, colors=colors).partition(
                                          [len(r[2]) for r in rows]))
                self._rev[entity] = []
        n = self._rows
        if n == 0:
            self.rec.flush()
            self._wall += time.perf_counter() - t0
            return
        idx = self._columns(self._t[:n], self._b[:n])
        send = self.rec.send_columns
        for k, raw in enumerate(self._raw):
            raw["frame"][:n, 5] = self._tips_of(k, n)
        derived = [self._derive(k, n) for k in range(len(self._raw))]
        span = self._span
        if self.force_scale is None:
            # typical, not peak, forces get a visible length: the median is drawn 0.4 R long.  (Scaled on the
            # 95th percentile, the robot's arrows were 1.9 mm at the median: its reversal spikes set the scale.)
            # (at least a tenth of the 95th percentile: a start from rest has a median near zero)
            typical = max(max(float(np.median(L)), 0.1 * float(np.percentile(L, 95)))
                          for L in (np.linalg.norm(d["vec"][:, -1], axis=-1) for d in derived))
            raw_scale = 0.4 * span / (typical or 1.0)
            mag = 10 ** math.floor(math.log10(raw_scale))
            self.force_scale = max(v * mag for v in (1, 2, 5) if v * mag <= raw_scale)
            self._log_info()
        for k, b in enumerate(self._bodies):
            send(self._body_path[b], idx, rr.Transform3D.columns(translation=self._pose[:n, k, :3],
                                                                  quaternion=self._pose[:n, k, 3:]))
        for w, raw, d in zip(self.aero.wings, self._raw, derived):
            send(f"plots/{w.name}/lift", idx, rr.Scalars.columns(scalars=d["lift"]))
            send(f"plots/{w.name}/drag", idx, rr.Scalars.columns(scalars=d["drag"]))
            send(f"plots/{w.name}/angles", idx, rr.Scalars.columns(scalars=np.degrees(raw["ang"][:n])))
            for k, (state, _) in enumerate(WAKE_STATES):
                send(f"plots/{w.name}/wake/{state}", idx, rr.Scalars.columns(scalars=raw["wake"][:n, k]))
            for c, comp in enumerate(SERIES):
                send(f"world/forces/{w.name}/{comp}", idx,
                     rr.Arrows3D.columns(origins=d["org"][:, c],
                                         vectors=_clipped(d["vec"][:, c] * self.force_scale, ARROW_CLIP * span)))
            tips = raw["frame"][:n, 5]
            send(f"world/tip/{w.name}", idx, rr.Points3D.columns(positions=tips))
            self._tips[w.name].append(tips[self._tip_from:].copy())
            if self.strip_arrows:
                ns = w.decl.wing.n_strips
                tot = raw["arr"][:n, -1]
                F = tot[:, 0, :, None] * raw["frame"][:n, None, 0] - tot[:, 1, :, None] * raw["frame"][:n, None, 1]
                send(f"world/strip_forces/{w.name}", idx, rr.Arrows3D.columns(
                    origins=raw["pts"][:n].reshape(-1, 3),
                    vectors=F.reshape(-1, 3) * self.force_scale).partition([ns] * n))
        for name, rows in self._points.items():
            if rows:
                ts = np.array([r[0] for r in rows])
                pts = np.array([r[2] for r in rows])
                send(f"world/{name}", self._columns(ts, [r[1] for r in rows]), rr.Points3D.columns(positions=pts))
                # the drawn path is the last PATH_POINTS points: only those are kept (memory stays bounded), and
                # it is redrawn at most every PATH_EVERY_S of simulated time (each redraw is a whole line strip:
                # at every flush, twice a wingbeat, it made most of the file)
                path = np.concatenate(self._paths.get(name, []) + [pts])[-PATH_POINTS:]
                self._paths[name] = [path]
                if float(ts[-1]) >= self._path_logged.get(name, -math.inf) + PATH_EVERY_S or final:
                    self._path_logged[name] = float(ts[-1])
                    self._set_time(float(ts[-1]), int(rows[-1][1]))
                    self.rec.log(f"world/{name}_path", rr.LineStrips3D([path], colors=[[40, 160, 60]]))
                self._points[name] = []
        for name, rows in self._extra.items():
            if rows:
                send(f"plots/extra/{name}", self._columns([r[0] for r in rows], [r[1] for r in rows]),
                     rr.Scalars.columns(scalars=np.array([r[2] for r in rows])))
                self._extra[name] = []
        self.rec.flush()
        self._segment_logged += n
        self._rows = 0
        self._tip_from = 0
        if not final and self.segment_rows is not None and self._segment_logged >= self.segment_rows:
            self._next_segment()
        self._wall += time.perf_counter() - t0

    def _derive(self, k: int, n: int) -> dict:
        """Batched: every component's force vector, lift, drag and point of action of wing ``k`` for ``n`` rows."""
        raw = self._raw[k]
        wing = self.aero.wings[k].decl.wing
        arr = raw["arr"][:n]  # (n, C, 3, strips)
        fr = raw["frame"][:n]
        FN, FP, M = arr[:, :, 0], arr[:, :, 1], arr[:, :, 2]
        vec = FN.sum(axis=2)[..., None] * fr[:, None, 0] - FP.sum(axis=2)[..., None] * fr[:, None, 1]
        vec[:, -1] = fr[:, 4]  # the wrench written to MuJoCo
        lift = np.einsum("ncj,nj->nc", vec, fr[:, 2])
        drag = -np.einsum("ncj,nj->nc", vec, fr[:, 3]) * raw["dir"][:n, None]
        # where each acts: |F_N|-weighted strip point, moved along the chord by b (zeta - a) = -M/F_N
        arm = FN * wing.b
        safe = np.abs(arm) > 1e-300
        off = np.clip(np.where(safe, -M / np.where(safe, arm, 1.0), 0.0), -1.0 - wing.a, 1.0 - wing.a) * wing.b
        weights = np.abs(FN)
        wsum = weights.sum(axis=2, keepdims=True)
        wn = np.where(wsum > 0, weights / np.where(wsum > 0, wsum, 1.0), 1.0 / wing.n_strips)
        org = np.einsum("ncs,nsj->ncj", wn, raw["pts"][:n]) + (wn * off).sum(axis=2)[..., None] * fr[:, None, 1]
        return {"vec": vec, "lift": lift, "drag": drag, "org": org}

    # -- end ------------------------------------------------------------------
    @property
    def wall_s(self) -> float:
        """Wall time spent logging steps and flushing so far, s (the start-up is in ``setup_s``)."""
        return self._wall

    @property
    def logged_steps(self) -> int:
        return self._logged

    def close(self, summary: dict | None = None) -> None:
        """Flush everything, write the summary and close the file."""
        if self._closed:
            return
        self.flush(final=True)
        if summary:
            self._summary = summary
            self._log_info()
            self.rec.send_property("summary", self.rr.AnyValues(**{k: json.dumps(v, default=str)
                                                                   for k, v in summary.items()}))
        try:
            self.aero.remove_observer(self._on_step)
        except ValueError:
            pass
        self.rec.flush()
        self.rec.disconnect()
        self._closed = True

    def __enter__(self) -> "RerunRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
