"""Onset of a granular surface flow in a narrow inclined channel (docs/model.md).

``problems.granular.run(...)`` runs the model once from Python, as
``granular-flow run`` does (:func:`problems.granular.app.api.run`);
``problems.granular.ensemble(...)`` runs many, as ``granular-flow ensemble``
does (:func:`problems.granular.app.ensemble_run.ensemble`);
``problems.granular.fit(...)`` fits the friction coefficients to measured
flow rates, as ``granular-flow fit`` does (:func:`problems.granular.studies.fit.fit`)."""
from .. import __version__  # noqa: F401  (the distribution's version)
from .errors import InputError

__all__ = ["run", "ensemble", "fit", "RunResult", "RunConfig", "InputError", "GranularChannel",
           "GranularChannelDAE", "ChannelParams", "ParameterError"]


def __getattr__(name):
    # The systems import scipy (0.3 s); loaded when first used, so
    # that the command line answers a bad input without waiting for them.
    if name in ("ChannelParams", "ParameterError"):
        from .model import params
        return getattr(params, name)
    if name == "run":
        from .app.api import run
        return run
    if name == "ensemble":
        from .app.ensemble_run import ensemble
        return ensemble
    if name == "fit":
        from .studies.fit import fit
        return fit
    if name == "RunResult":
        from .app.runner import RunResult
        return RunResult
    if name == "RunConfig":
        from .app.config import RunConfig
        return RunConfig
    if name == "GranularChannel":
        from .model.channel import GranularChannel
        return GranularChannel
    if name == "GranularChannelDAE":
        from .model.channel_dae import GranularChannelDAE
        return GranularChannelDAE
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
