"""Wing declarations in MJCF files.

A vehicle's MJCF file declares each aerodynamic wing in a ``<custom>`` text
field named ``flapsim.wing.<name>``, whose data is a list of ``key=value``
pairs separated by ``;``.  MuJoCo and dm_control load such a file unchanged.
Example::

    <custom>
      <text name="flapsim.wing.right" data="body=wing_right; stroke=stroke_right; pitch=pitch_right;
            planform=drosophila; R=0.25; r_inactive=0.06; strips=20"/>
    </custom>

Keys (lengths in m, in the wing body's frame; vectors as three numbers):

========== ========================================================= ==========
key        meaning                                                   default
========== ========================================================= ==========
body       the wing body (required)
stroke     hinge joint of the stroke (sweep), on the body chain      none
deviation  hinge joint of the deviation (plunge)                     none
pitch      hinge joint of the pitch (feathering)                     none
planform   ``drosophila``, ``rectangle``, ``ellipse`` or ``edges``     (required)
R          tip radius from the stroke axis, m                        (required)
r_root     root offset (innermost planform radius), m                shape's own / 0
chord      chord of a rectangle, m
max_chord  maximum chord of an ellipse, m
a          hinge position in semichords (rectangle, ellipse)         -0.5
edges      name of a ``<numeric>`` with rows ``r x_le x_te`` (m)
strips     number of spanwise strips                                 20
r_inactive radius inboard of which no force is produced, m           0
spacing    ``uniform`` or ``cosine`` strips                          uniform
origin     point of the pitch axis on the stroke axis (r = 0)        0 0 0
span       direction of the pitch axis, root to tip                  0 1 0
chord_axis chordwise direction, leading to trailing edge             1 0 0
up         stroke-plane normal ("up"), in the frame of the body      0 0 1
           that carries the stroke joint (the world if none)
========== ========================================================= ==========

The fluid is MuJoCo's ``<option density="..."/>`` (kg/m^3), which must be
positive.  Every problem raises :class:`DeclarationError` naming the element.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from ..wing import GeometryError, Planform, Wing

__all__ = ["DeclarationError", "WingDeclaration", "parse_declarations", "PREFIX"]

PREFIX = "flapsim.wing."

_KEYS = {
    "body", "stroke", "deviation", "pitch", "planform", "R", "r_root", "chord", "max_chord", "a", "edges",
    "strips", "r_inactive", "spacing", "origin", "span", "chord_axis", "up",
}
_PLANFORMS = {
    "drosophila": ({"R"}, {"r_root"}),
    "rectangle": ({"R", "chord"}, {"r_root", "a"}),
    "ellipse": ({"R", "max_chord"}, {"r_root", "a"}),
    "edges": ({"edges"}, set()),
}
_PLANFORM_KEYS = {"R", "r_root", "chord", "max_chord", "a", "edges"}


class DeclarationError(ValueError):
    """A wing declaration in the MJCF file is missing, misspelt or inconsistent."""


@dataclasses.dataclass(frozen=True, eq=False)
class WingDeclaration:
    """One wing as declared in the model, resolved to ids.

    Attributes
    ----------
    name : str
        The wing's name (after ``flapsim.wing.``).
    body_id : int
    stroke_joint, deviation_joint, pitch_joint : int or None
        Joint ids (hinges on the body chain), where declared.
    wing : Wing
        Geometry and strips.
    origin, span, chord_axis : ndarray, shape (3,)
        In the wing body's frame: r = 0 on the pitch axis, and unit vectors.
    up : ndarray, shape (3,)
        Unit stroke-plane normal in the frame of ``up_body``.
    up_body : int
        Body carrying the stroke joint (0, the world, if none).
    """

    name: str
    element: str
    body_id: int
    stroke_joint: int | None
    deviation_joint: int | None
    pitch_joint: int | None
    wing: Wing
    origin: np.ndarray
    span: np.ndarray
    chord_axis: np.ndarray
    up: np.ndarray
    up_body: int


def _fields(element: str, data: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for part in data.replace("\n", " ").split(";"):
        part = part.strip()
        if not part:
            continue
        if "=" not in part:
            raise DeclarationError(f"<text name='{element}'>: '{part}' is not a key=value pair")
        key, value = (s.strip() for s in part.split("=", 1))
        if key not in _KEYS:
            raise DeclarationError(
                f"<text name='{element}'>: unknown key '{key}'; known keys: {', '.join(sorted(_KEYS))}"
            )
        if key in out:
            raise DeclarationError(f"<text name='{element}'>: key '{key}' given twice")
        out[key] = value
    return out


def _number(element, key, value, *, positive=False, nonneg=False) -> float:
    try:
        x = float(value)
    except ValueError:
        raise DeclarationError(f"<text name='{element}'>: {key}='{value}' is not a number") from None
    if not math.isfinite(x) or (positive and x <= 0.0) or (nonneg and x < 0.0):
        need = "a positive" if positive else ("a non-negative" if nonneg else "a finite")
        raise DeclarationError(f"<text name='{element}'>: {key} must be {need} number, got {value}")
    return x


def _vector(element, key, value) -> np.ndarray:
    try:
        v = np.array([float(s) for s in value.split()])
    except ValueError:
        raise DeclarationError(f"<text name='{element}'>: {key}='{value}' is not three numbers") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise DeclarationError(f"<text name='{element}'>: {key} needs three finite numbers, got '{value}'")
    return v


def _unit(element, key, v) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n == 0.0:
        raise DeclarationError(f"<text name='{element}'>: {key} must not be the zero vector")
    return v / n


def _name(model, obj, i) -> str:
    return mujoco.mj_id2name(model, obj, i) or f"#{i}"


def _texts(model) -> list[tuple[str, str]]:
    raw = bytes(model.text_data)
    out = []
    for i in range(model.ntext):
        adr, size = int(model.text_adr[i]), int(model.text_size[i])
        data = raw[adr: adr + size].split(b"\0", 1)[0].decode()
        out.append((_name(model, mujoco.mjtObj.mjOBJ_TEXT, i), data))
    return out


def _planform(element, f, model) -> Planform:
    kind = f.get("planform")
    if kind is None:
        raise DeclarationError(f"<text name='{element}'>: missing key 'planform' ({', '.join(_PLANFORMS)})")
    if kind not in _PLANFORMS:
        raise DeclarationError(f"<text name='{element}'>: unknown planform '{kind}'; known: {', '.join(_PLANFORMS)}")
    need, may = _PLANFORMS[kind]
    for k in sorted(need - f.keys()):
        raise DeclarationError(f"<text name='{element}'>: planform '{kind}' needs key '{k}'")
    extra = (f.keys() & _PLANFORM_KEYS) - need - may
    if extra:
        raise DeclarationError(f"<text name='{element}'>: planform '{kind}' does not take key(s) {sorted(extra)}")
    num = {k: _number(element, k, f[k]) for k in ("R", "r_root", "chord", "max_chord", "a") if k in f}
    try:
        if kind == "drosophila":
            return Planform.drosophila(R=num["R"], r_root=num.get("r_root"))
        if kind == "rectangle":
            return Planform.rectangle(R=num["R"], chord=num["chord"], r_root=num.get("r_root", 0.0), a=num.get("a", -0.5))
        if kind == "ellipse":
            return Planform.ellipse(R=num["R"], max_chord=num["max_chord"], r_root=num.get("r_root", 0.0),
                                    a=num.get("a", -0.5))
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, f["edges"])
        if nid < 0:
            raise DeclarationError(f"<text name='{element}'>: edges='{f['edges']}' names no <numeric> element")
        adr, size = int(model.numeric_adr[nid]), int(model.numeric_size[nid])
        data = np.asarray(model.numeric_data[adr: adr + size], dtype=float)
        if data.size % 3 or data.size < 6:
            raise DeclarationError(
                f"<numeric name='{f['edges']}'>: needs rows of 'r x_le x_te' (a multiple of 3 values, >= 2 rows), "
                f"got {data.size} values"
            )
        rows = data.reshape(-1, 3)
        return Planform.from_edges(rows[:, 0], rows[:, 1], rows[:, 2], name=f["edges"])
    except GeometryError as exc:
        raise DeclarationError(f"<text name='{element}'>: {exc}") from None


def _ancestors(model, body: int) -> list[int]:
    chain = [body]
    while body != 0:
        body = int(model.body_parentid[body])
        chain.append(body)
    return chain


def _geom_points(model, body: int):
    """(geom name, corners of its bounding box in the body frame (8, 3)) for every geom of ``body``."""
    for g in range(model.ngeom):
        if int(model.geom_bodyid[g]) != body:
            continue
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, model.geom_quat[g])
        rot = rot.reshape(3, 3)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half + centre
        yield _name(model, mujoco.mjtObj.mjOBJ_GEOM, g), model.geom_pos[g] + corners @ rot.T


def _span_extent(model, body: int, origin: np.ndarray, span: np.ndarray) -> tuple[float, str]:
    """Farthest reach of the body's geoms along ``span`` from ``origin`` (body frame), m."""
    best, best_name = -math.inf, ""
    for name, pts in _geom_points(model, body):
        reach = float(np.max((pts - origin) @ span))
        if reach > best:
            best, best_name = reach, name
    return best, best_name


def _chord_extent(model, body: int, origin: np.ndarray, chord: np.ndarray) -> tuple[float, float]:
    """Extent of the body's geoms along ``chord`` from ``origin`` (body frame): (lowest, highest), m."""
    lo, hi = math.inf, -math.inf
    for _, pts in _geom_points(model, body):
        proj = (pts - origin) @ chord
        lo, hi = min(lo, float(proj.min())), max(hi, float(proj.max()))
    return lo, hi


#: Most strips per wing: each strip carries a shedding buffer and remembered filaments (about 1.2 MB
#: per 10 strips); beyond this the memory, not the accuracy, is what grows (40 strips are within 0.5 %).
MAX_STRIPS = 2000


def _check_joint_roles(model, element, f, joints, body, span, up) -> None:
    """At the reference pose the pitch axis runs along the span and the stroke axis across it (along ``up``)."""
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)
    span_w = d.xmat[body].reshape(3, 3) @ span
    for role, want_along in (("pitch", True), ("stroke", False)):
        j = joints[role]
        if j is None:
            continue
        c = abs(float(d.xaxis[j] @ span_w))
        if want_along and c < 0.7:
            raise DeclarationError(
                f"<text name='{element}'>: the pitch joint '{f['pitch']}' turns about an axis {math.degrees(math.acos(min(c, 1))):.0f} "
                f"deg from the span: a wing pitches about its span (are stroke and pitch swapped?)")
        if not want_along and c > 0.7:
            raise DeclarationError(
                f"<text name='{element}'>: the stroke joint '{f['stroke']}' turns about the span: a wing strokes "
                f"about an axis across its span (are stroke and pitch swapped?)")


def parse_declarations(model: mujoco.MjModel, density: float | None = None) -> list[WingDeclaration]:
    """Every ``flapsim.wing.*`` declaration of ``model``, validated and resolved.

    ``density`` (kg/m^3) is the fluid's, by default the model's ``opt.density``."""
    density = float(model.opt.density) if density is None else float(density)
    decls = []
    texts = [(n, d) for n, d in _texts(model) if n.startswith(PREFIX)]
    near = [n for n, _ in _texts(model) if "flapsim" in n.lower() and not n.startswith(PREFIX)]
    if near:
        raise DeclarationError(f"<text name='{near[0]}'>: wing declarations must be named '{PREFIX}<wing name>'")
    if not texts:
        raise DeclarationError(
            f"the model declares no wing: add <custom><text name='{PREFIX}<name>' data='body=...; planform=...'/>"
        )
    if not (math.isfinite(density) and density > 0.0):
        raise DeclarationError(
            f"the fluid density is {density}: set <option density='...'/> to the fluid's density in kg/m^3"
            + (" (a copy of a model that flapsim has bound has density 0 and the wing joints' added armature: "
               "flapsim keeps the density itself and switches MuJoCo's own fluid forces off; copy or load the "
               "model before binding it, or bind the original again)" if density == 0.0 else "")
        )
    used_bodies: dict[int, str] = {}
    for element, data in texts:
        name = element[len(PREFIX):]
        if not name:
            raise DeclarationError(f"<text name='{element}'>: the wing needs a name after '{PREFIX}'")
        f = _fields(element, data)
        if "body" not in f:
            raise DeclarationError(f"<text name='{element}'>: missing key 'body' (the wing body)")
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f["body"])
        if body <= 0:
            raise DeclarationError(f"<text name='{element}'>: body='{f['body']}' names no body of the model")
        if body in used_bodies:
            raise DeclarationError(f"<text name='{element}'>: body '{f['body']}' is already the wing '{used_bodies[body]}'")
        used_bodies[body] = name
        chain = _ancestors(model, body)
        joints: dict[str, int | None] = {}
        for role in ("stroke", "deviation", "pitch"):
            if role not in f:
                joints[role] = None
                continue
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f[role])
            if j < 0:
                raise DeclarationError(f"<text name='{element}'>: {role}='{f[role]}' names no joint of the model")
            if int(model.jnt_type[j]) != int(mujoco.mjtJoint.mjJNT_HINGE):
                raise DeclarationError(f"<text name='{element}'>: {role} joint '{f[role]}' must be a hinge")
            for other, jo in joints.items():
                if jo == j:
                    raise DeclarationError(f"<text name='{element}'>: joint '{f[role]}' is named both {other} and {role}")
            if int(model.jnt_bodyid[j]) not in chain:
                raise DeclarationError(
                    f"<text name='{element}'>: {role} joint '{f[role]}' is not on the chain of body '{f['body']}' "
                    f"(it moves body '{_name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[j]))}')"
                )
            joints[role] = j
        planform = _planform(element, f, model)
        strips_raw = f.get("strips", "20")
        if not (strips_raw.isascii() and strips_raw.isdigit()) or not 1 <= int(strips_raw) <= MAX_STRIPS:
            raise DeclarationError(f"<text name='{element}'>: strips must be an integer from 1 to {MAX_STRIPS}, "
                                   f"got '{strips_raw}'")
        spacing = f.get("spacing", "uniform")
        if spacing not in ("uniform", "cosine"):
            raise DeclarationError(f"<text name='{element}'>: spacing must be 'uniform' or 'cosine', got '{spacing}'")
        r_inactive = _number(element, "r_inactive", f.get("r_inactive", "0"), nonneg=True)
        try:
            wing = Wing.from_planform(planform, int(strips_raw), r_inactive=r_inactive, spacing=spacing)
        except GeometryError as exc:
            raise DeclarationError(f"<text name='{element}'>: {exc}") from None
        origin = _vector(element, "origin", f.get("origin", "0 0 0"))
        span = _unit(element, "span", _vector(element, "span", f.get("span", "0 1 0")))
        chord = _unit(element, "chord_axis", _vector(element, "chord_axis", f.get("chord_axis", "1 0 0")))
        if abs(float(span @ chord)) > 1e-6:
            raise DeclarationError(f"<text name='{element}'>: span and chord_axis must be perpendicular")
        up = _unit(element, "up", _vector(element, "up", f.get("up", "0 0 1")))
        reach, geom = _span_extent(model, body, origin, span)
        if not math.isfinite(reach):
            raise DeclarationError(f"<text name='{element}'>: body '{f['body']}' has no geom to carry the wing")
        if planform.R > reach * (1 + 1e-3) + 1e-6:
            raise DeclarationError(
                f"<text name='{element}'>: the planform reaches R = {planform.R:.6g} m but the geoms of body "
                f"'{f['body']}' reach only {reach:.6g} m from the stroke axis (farthest: geom '{geom}')"
            )
        # the chord: the planform must lie over the geoms along chord_axis (from the LE to the TE), not beside them
        c_lo = float(np.min(-wing.b * (1.0 + wing.a)))  # leading edges, m along chord_axis from the hinge line
        c_hi = float(np.max(wing.b * (1.0 - wing.a)))  # trailing edges
        g_lo, g_hi = _chord_extent(model, body, origin, chord)
        tol = 0.15 * (c_hi - c_lo) + 1e-6
        if c_hi > g_hi + tol or c_lo < g_lo - tol:
            flipped = -c_lo <= g_hi + tol and c_hi <= -g_lo + tol  # it would fit the other way round
            why = ("chord_axis points from the trailing edge to the leading edge of the geoms: flip it"
                   if flipped else "the planform's chords are larger than the geoms (units? flapsim takes metres)")
            raise DeclarationError(
                f"<text name='{element}'>: the planform spans {c_lo:.4g} to {c_hi:.4g} m along chord_axis but the "
                f"geoms of body '{f['body']}' only {g_lo:.4g} to {g_hi:.4g} m: {why}")
        _check_joint_roles(model, element, f, joints, body, span, up)
        stroke = joints["stroke"]
        up_body = int(model.body_parentid[int(model.jnt_bodyid[stroke])]) if stroke is not None else 0
        decls.append(WingDeclaration(name, element, body, stroke, joints["deviation"], joints["pitch"], wing,
                                     origin, span, chord, up, up_body))
    return decls
