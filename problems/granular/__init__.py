"""Onset of a granular surface flow in a narrow inclined channel (SPEC.md)."""
from .channel import GranularChannel
from .channel_dae import GranularChannelDAE
from .params import ChannelParams, ParameterError

__all__ = ["GranularChannel", "GranularChannelDAE", "ChannelParams", "ParameterError"]
