"""Validation beyond the paper's one case: kinematics sweeps, the steady revolving wing, input sensitivity.

Every Robofly figure here is a periodic state (:func:`flapsim.robofly.run` with ``cycles=None``) of the
full model with half the Kutta-Joukowski added mass (the paper's best fit, Fig. 22).  Measurements are
shown only where one is published for the same kinematics; the sources are named in each row.

* :func:`sweep`: the seven rotation timings of Sane & Dickinson 2001 (J. Exp. Biol. 204:2607, Fig. 6) on
  the Robofly wingbeat, stroke amplitude 60 and 180 deg at 50 deg angle of attack, and the steady
  revolving wing at constant angle of attack against the translational coefficients measured on the
  same robot (Dickinson, Lehmann & Sane 1999, Science 284:1954, the fits Sane & Dickinson 2001 use:
  C_L = 0.225 + 1.58 sin(2.13 alpha - 7.20), C_D = 1.92 - 1.55 cos(2.04 alpha - 9.82), alpha in degrees).
* :func:`sensitivity`: how the Robofly lift and drag move with each approximate input.
"""

from __future__ import annotations

import math

import numpy as np

from . import robofly as rf
from .aero import AeroConfig, Descent, Shedding
from .kinematics import ROTATION_TIMINGS

__all__ = ["sweep", "sensitivity", "revolving_wing", "sane_dickinson_fit", "format_table"]

KF = 0.5  # the paper's best-fit Kutta-Joukowski fraction (Fig. 22)
MEASURED_SOURCE = "Dickinson's Robofly, the paper's Sections 9.1-9.2 (its exact flip timing is not published)"


def sane_dickinson_fit(alpha_deg: float) -> tuple[float, float]:
    """The measured translational (steady revolving) lift and drag coefficients at ``alpha_deg`` degrees
    (Dickinson, Lehmann & Sane 1999, as fitted there)."""
    a = float(alpha_deg)
    return (0.225 + 1.58 * math.sin(math.radians(2.13 * a - 7.20)),
            1.92 - 1.55 * math.cos(math.radians(2.04 * a - 9.82)))


def _periodic(progress, label, *, may_drift: bool = False, **kwargs) -> dict:
    """One case flown to its periodic state.  ``may_drift``: a case whose wake is known not to settle (the
    first round's, tests/test_wake_periodic.py) reports the last of the most cycles a periodic run may take
    (the error's own means), with ``converged_after_cycles`` None, instead of failing the table."""
    if progress:
        progress(f"[flapsim robofly] {label}")
    try:
        r = rf.run(kutta_fraction=KF, cycles=None, **kwargs)
    except rf.NotPeriodicError as exc:
        if not may_drift:
            raise
        return {"case": label, "lift_N": exc.lift, "drag_N": exc.drag, "converged_after_cycles": None,
                "cycles": exc.cycles}
    return {"case": label, "lift_N": r.cycle_mean_lift, "drag_N": r.cycle_mean_drag,
            "converged_after_cycles": r.converged_after}


def revolving_wing(alpha_deg: float, *, strips: int = 20, config: AeroConfig | None = None) -> tuple[float, float]:
    """(C_L, C_D) of the Robofly wing revolving at constant speed and angle of attack, once steady.

    The model alone (no MuJoCo): the wing revolves at 0.94 rad/s (the Robofly stroke's mean rate) with a
    fixed pitch until its reference strip has travelled 250 semichords (the Wagner function is then
    within 1e-4 of 1); there is no reversal, so no returning wake.  Coefficients are referred to
    0.5 rho Omega^2 sum(c r^2 dr) over the active strips.
    """
    from .aero import Components, StripKinematics, WingAero
    from .wing import Planform, Wing

    wing = Wing.from_planform(Planform.drosophila(R=0.25), strips, r_inactive=0.06)
    cfg = config or AeroConfig(components=Components(), kutta_fraction=KF)
    aero = WingAero(wing, rho=880.0, config=cfg)
    st = aero.initial_state()
    omega = 2.0 * 2.0 * rf.STROKE_AMPLITUDE * rf.FREQUENCY_HZ
    ref = int(np.argmax(wing.b))
    dt = 0.006
    n = int(math.ceil(250.0 * wing.b[ref] / (omega * wing.r[ref]) / dt))
    alpha = math.radians(alpha_deg)
    lift = drag = 0.0
    tail = 0
    for i in range(n):
        # moving towards -theta (the forward stroke), chord at beta = alpha from the stroke plane
        kin = StripKinematics.from_angles(wing, theta=-omega * i * dt, theta_dot=-omega, theta_ddot=0.0,
                                          beta=alpha, beta_dot=0.0, beta_ddot=0.0)
        L = aero.step(st, kin, dt)
        if i >= n - 50:
            lift += L.vertical()
            drag -= L.horizontal()  # F_H is towards -theta, the direction of motion: drag opposes it
            tail += 1
    q = 0.5 * 880.0 * omega**2 * float(np.sum(2.0 * wing.b * wing.r**2 * wing.dr))
    return lift / tail / q, drag / tail / q


def sweep(progress=None) -> dict:
    """The validation across kinematics (see the module docstring); a dict of row lists."""
    timings = []
    for name, (dur, start) in ROTATION_TIMINGS.items():
        row = _periodic(progress, f"timing {name} (flip {dur:g}, start {start:+g})", timing=name)
        row.update(flip_duration=dur, flip_start=start, timing=name)
        if name == "advanced":
            row.update(measured_lift_N=rf.MEASURED_LIFT_N, measured_drag_N=rf.MEASURED_DRAG_N, source=MEASURED_SOURCE)
        timings.append(row)
    amplitudes = []
    for total_deg in (60.0, 180.0):
        pat = rf.pattern("advanced", amplitude=math.radians(total_deg / 2), alpha=math.radians(50.0))
        row = _periodic(progress, f"stroke amplitude {total_deg:g} deg at 50 deg", wingbeat=pat)
        row["amplitude_deg"] = total_deg
        amplitudes.append(row)
    revolving = []
    for a in range(0, 91, 10):
        if progress:
            progress(f"[flapsim robofly] steady revolving wing at {a} deg")
        cl, cd = revolving_wing(a)
        fl, fd = sane_dickinson_fit(a)
        revolving.append({"alpha_deg": a, "C_L": cl, "C_D": cd, "fit_C_L": fl, "fit_C_D": fd})
    return {"timings": timings, "amplitudes": amplitudes, "revolving": revolving}


def sensitivity(progress=None) -> dict:
    """Robofly's periodic-state lift and drag with one approximate input changed at a time."""
    from .wing import Planform

    base = _periodic(progress, "default")
    rows = [dict(base, input="default", value="drosophila; K 0.95; flip 0.1, -0.1; 0.06 m")]

    def add(inp, value, may_drift=False, **kw):
        r = _periodic(progress, f"{inp} = {value}", may_drift=may_drift, **kw)
        r.update(input=inp, value=value, lift_change=r["lift_N"] / base["lift_N"] - 1.0,
                 drag_change=r["drag_N"] / base["drag_N"] - 1.0)
        rows.append(r)

    for k in (0.9, 0.99):
        add("stroke sharpness K", f"{k:g}", wingbeat=rf.pattern(sharpness=k))
    for dur in (0.08, 0.12):
        add("flip duration", f"{dur:g}", wingbeat=rf.pattern((dur, -dur)))
    for start in (-0.12, -0.08):
        add("flip start", f"{start:+g}", wingbeat=rf.pattern((0.1, start)))
    xml = rf.model_path(rf.ROBOFLY).read_text()
    for r_in in (0.05, 0.07):
        add("r_inactive", f"{r_in:g} m", model=_robofly_model(xml.replace("r_inactive=0.06", f"r_inactive={r_in}")))
    dro = Planform.drosophila(R=0.25)
    span = dro.R - dro.r_root
    max_chord = 4.0 * dro.area() / (math.pi * span)  # the same area, R and root
    add("planform", f"ellipse, same area (max chord {1000 * max_chord:.1f} mm)",
        model=_robofly_model(xml.replace("planform=drosophila; R=0.25",
                                         f"planform=ellipse; R=0.25; max_chord={max_chord:.6f}; "
                                         f"r_root={dro.r_root:.6f}")))
    add("Wagner coefficients", "R. T. Jones", config=AeroConfig(kutta_fraction=KF, wagner="rt_jones"))
    add("Küssner coefficients", "Sears-Sparks (the paper's)", config=AeroConfig(kutta_fraction=KF, kussner="paper"))
    add("filament descent", "eq. (118) from the model's lift",
        config=AeroConfig(kutta_fraction=KF, descent=Descent.MOMENTUM))
    add("wake", "the paper's literal one-way wake", config=AeroConfig.paper_literal(kutta_fraction=KF))
    add("wake", "first round: wakeless shedding, eq. (118)", may_drift=True,
        config=AeroConfig(kutta_fraction=KF, shedding=Shedding.QUASI_STEADY, descent=Descent.MOMENTUM))
    return {"rows": rows}


def _robofly_model(xml: str):
    import mujoco

    return mujoco.MjModel.from_xml_string(xml)  # robofly.xml has no file assets


def format_table(table: dict) -> str:
    """The tables of :func:`sweep` or :func:`sensitivity` as text."""
    out = []
    if "timings" in table:
        out.append("Robofly wingbeat (160 deg, 45 deg), full model with 1/2 KJ, periodic state:")
        out.append(f"{'timing':<20}{'flip':>6}{'start':>7}{'lift N':>9}{'drag N':>9}{'cycles':>7}   measured")
        for r in table["timings"]:
            meas = (f"{r['measured_lift_N']:.2f} / {r['measured_drag_N']:.2f} N ({r['source']})"
                    if "measured_lift_N" in r else "none published for these kinematics")
            out.append(f"{r['timing']:<20}{r['flip_duration']:>6g}{r['flip_start']:>+7g}{r['lift_N']:9.3f}"
                       f"{r['drag_N']:9.3f}{r['converged_after_cycles']:>7}   {meas}")
        out.append("stroke amplitude at 50 deg angle of attack (advanced timing):")
        for r in table["amplitudes"]:
            out.append(f"{r['amplitude_deg']:>6g} deg peak to peak{'':<7}{r['lift_N']:9.3f}{r['drag_N']:9.3f}"
                       f"{r['converged_after_cycles']:>7}   none published for these kinematics")
        out.append("steady revolving wing (no reversal), against the measured translational fits "
                   "(Dickinson, Lehmann & Sane 1999):")
        out.append(f"{'alpha deg':>10}{'C_L':>8}{'fit':>8}{'C_D':>8}{'fit':>8}")
        for r in table["revolving"]:
            out.append(f"{r['alpha_deg']:>10}{r['C_L']:8.3f}{r['fit_C_L']:8.3f}{r['C_D']:8.3f}{r['fit_C_D']:8.3f}")
    else:
        out.append("Robofly, full model with 1/2 KJ, periodic state; one input changed at a time:")
        out.append(f"{'input':<24}{'value':<46}{'lift N':>8}{'change':>8}{'drag N':>8}{'change':>8}")
        for r in table["rows"]:
            lc = f"{100 * r['lift_change']:+.1f}%" if "lift_change" in r else ""
            dc = f"{100 * r['drag_change']:+.1f}%" if "drag_change" in r else ""
            out.append(f"{r['input']:<24}{r['value']:<46}{r['lift_N']:8.3f}{lc:>8}{r['drag_N']:8.3f}{dc:>8}"
                       + ("" if r.get("converged_after_cycles", 0) is not None
                          else f"   still drifting: its {r['cycles']}th (last) cycle"))
    return "\n".join(out)
