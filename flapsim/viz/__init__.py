"""Visualisation of flapsim runs.  Nothing here is imported unless asked for (Rerun stays off the hot path)."""

__all__ = ["RerunRecorder"]


def __getattr__(name):
    if name == "RerunRecorder":
        from .recorder import RerunRecorder

        return RerunRecorder
    raise AttributeError(name)
