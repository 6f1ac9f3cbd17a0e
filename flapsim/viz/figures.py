"""Matplotlib figures of a hover run (``flapsim hover --plot PATH``), drawn off screen (Agg).

Three panels against simulated time: the centre of mass and the setpoint (cm, per axis), the attitude (deg),
and the command inputs in their own units with their limits, so that a saturated input shows.  matplotlib
is optional (``pip install "flapsim[plot]"``); without it :class:`FigureError` says so.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["FigureError", "hover_figure"]

#: One colour per axis and input, the same in the legend as on the trace.
COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")


class FigureError(RuntimeError):
    """The figure cannot be drawn (matplotlib missing) or written."""


def hover_figure(result, path, *, title: str = "") -> Path:
    """Write the figure of a :class:`flapsim.hover.sim.HoverResult` to ``path`` (PNG, PDF or SVG by suffix)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise FigureError('figures need matplotlib: pip install "flapsim[plot]"') from None
    r, path = result, Path(path)
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, constrained_layout=True)
    ax = axes[0]
    for k, name in enumerate("xyz"):
        ax.plot(r.t, 100 * r.position[:, k], color=COLOURS[k], lw=1.2, label=f"{name}")
        ax.plot(r.t, 100 * r.setpoint[:, k], color=COLOURS[k], lw=1.0, ls="--", label=f"{name} setpoint")
    ax.set_ylabel("centre of mass (cm)")
    ax.legend(ncol=3, fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax = axes[1]
    for k, name in enumerate(("roll", "pitch", "yaw")):
        ax.plot(r.t, r.rpy_deg[:, k], color=COLOURS[k], lw=1.0, label=name)
    ax.plot(r.t, r.tilt_deg, color="0.3", lw=0.8, ls=":", label="tilt from vertical")
    ax.set_ylabel("attitude (deg)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax = axes[2]
    limits = r.command_limits or {}
    names = list(limits) or [f"input {k}" for k in range(r.commands.shape[1])]
    units = _units(limits)
    for k, name in enumerate(names[:4]):
        lo, hi = limits.get(name, (None, None))
        span = (hi - lo) if lo is not None else 1.0
        # each input as a fraction of its range, so that four units share one axis and saturation shows at 0 or 1
        frac = (r.commands[:, k] - lo) / span if lo is not None else r.commands[:, k]
        ax.plot(r.t, frac, color=COLOURS[k], lw=1.0, label=f"{name} ({lo:g} to {hi:g} {units[k]})"
                if lo is not None else name)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.axhline(1.0, color="0.6", lw=0.6)
    ax.set_ylabel("command (fraction of its range)")
    ax.set_xlabel("time (s)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    if title:
        fig.suptitle(title, fontsize=10)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=110)
    except OSError as e:
        raise FigureError(f"--plot {path}: cannot write it ({e.strerror or e})") from None
    finally:
        plt.close(fig)
    return path


def _units(limits: dict) -> list[str]:
    from ..hover.drive import VOLTAGE_LIMITS, VoltageCommand
    from ..hover.wingbeat import WingbeatCommand

    if list(limits) == list(VOLTAGE_LIMITS):
        return list(VoltageCommand.UNITS)
    units = getattr(WingbeatCommand, "UNITS", ())
    return list(units) + [""] * max(0, len(limits) - len(units))

