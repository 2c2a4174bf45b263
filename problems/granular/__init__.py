"""Onset of a granular surface flow in a narrow inclined channel (docs/model.md)."""
from .. import __version__  # noqa: F401  (the distribution's version)
from .model.params import ChannelParams, ParameterError

__all__ = ["GranularChannel", "GranularChannelDAE", "ChannelParams", "ParameterError"]


def __getattr__(name):
    # The systems import numba and scipy (0.4 s); loaded when first used, so
    # that the command line answers a bad input without waiting for them.
    if name == "GranularChannel":
        from .model.channel import GranularChannel
        return GranularChannel
    if name == "GranularChannelDAE":
        from .model.channel_dae import GranularChannelDAE
        return GranularChannelDAE
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
