"""PNG plots of one run and of a sweep (the paper's Fig. 2, 3 and 4(a)).

A run draws ``summary`` by default (:data:`SUMMARY`); ``--plots all`` adds
one figure per observable and the wall profiles (:data:`ALL`).  The figures
are drawn on matplotlib's Agg canvas without pyplot, with fixed margins
instead of a tight layout, and their tick labels in plain text: what took
most of a figure's time (measured in docs/performance.md, "A run's own
time")."""
from __future__ import annotations

from pathlib import Path

import numpy as np

PROFILE_TIMES = (0.5, 1, 2, 5, 10, 20, 40, 80, 150, 200)
#: Which figures a run draws: ``summary`` alone, or ``all`` of them.
FIGURE_SETS = ("summary", "all")
SUMMARY, ALL = FIGURE_SETS


def _figure(figsize, rows: int = 1, cols: int = 1, **kw):
    """A figure on the Agg canvas and its axes (pyplot's ``subplots``
    without pyplot's figure manager)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=True, **kw)


def _colours(count: int):
    from matplotlib import colormaps

    return colormaps["viridis"](np.linspace(0.0, 0.9, max(count, 1)))


def _plain(v, _pos=None) -> str:
    return f"{v:g}"


def _plain_ticks(axis) -> None:
    """A logarithmic axis's tick labels as plain numbers (``0.1``, ``10``;
    its default labels are TeX, ``10^{-1}``, each parsed on every draw),
    and its unlabelled minor ticks at 2 and 5 times each power of ten (not
    at every integer multiple: each tick is an artist drawn)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    axis.set_major_formatter(FuncFormatter(_plain))
    axis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
    axis.set_minor_formatter(NullFormatter())


def _time_axis(ax, t, log_time: bool) -> None:
    """The time axis of a run's figure: logarithmic from its first output
    after 0 (a run from rest starts at t = 0) when at least two outputs are
    after 0, else linear."""
    ax.set_xlabel("t [√(d/g)]")
    after = np.unique(t[t > 0])
    if log_time and after.size >= 2:
        ax.set_xscale("log")
        ax.set_xlim(after[0], after[-1])
        _plain_ticks(ax.xaxis)


def _si_twin(ax, scale: float, label: str) -> None:
    """A right-hand axis in SI units: the model's value times ``scale``."""
    twin = ax.secondary_yaxis("right", functions=(lambda v: v * scale, lambda v: v / scale))
    twin.set_ylabel(label, fontsize=8)
    twin.tick_params(labelsize=7)


def _save(fig, out: Path, name: str, fmt: str, written: list) -> None:
    """``fig`` as ``out/name``, whole or not at all (a run stopped while it
    is drawn leaves no partial figure and no temporary file)."""
    from ..atomic import replace_atomically

    replace_atomically(out / name, lambda tmp: fig.savefig(tmp, dpi=120, format=fmt))
    written.append(name)


#: Axis labels in plain text: TeX labels would start matplotlib's mathtext
#: parser, whose first use costs more than drawing a figure.
_LABELS = {"Vs": "Vs [√(g d)]", "Q": "Q [d √(g d)]", "h": "<h> [d]", "lambda": "λ [d]"}


def run_figures(observables, fmt: str = "png", figures: str = SUMMARY) -> list[str]:
    """The names of the figures :func:`plot_run` draws for a run with these
    observables (``figures``: one of :data:`FIGURE_SETS`)."""
    if figures == SUMMARY:
        return [f"summary.{fmt}"]
    keys = [k for k in _LABELS if k in observables]
    names = [f"summary.{fmt}"] + [f"{k}.{fmt}" for k in keys if k != "lambda"]
    return names + ([f"wall_profiles.{fmt}"] if "V_wall" in observables else [])


def _summary_figure(t, sol, keys, angle: float, t_steady, log_time: bool):
    """The summary figure of :func:`plot_run` (``keys``: the observables
    drawn, in panel order), not yet saved."""
    from .outputs import VARIABLES

    labels = _LABELS
    si_units = {"Vs": "m/s", "Q": "mm²/s", "h": "mm", "lambda": "mm"}
    si_extra = {"Q": 1e6, "h": 1e3, "lambda": 1e3}      # m^2/s -> mm^2/s, m -> mm
    fig, axes = _figure((9, 6.5), 2, 2, sharex=True)
    for ax, key in zip(axes.flat, keys):
        ax.plot(t, sol[key], "-", color="C0")
        ax.set_ylabel(labels[key])
        _si_twin(ax, VARIABLES[key][1] * si_extra.get(key, 1.0), si_units[key])
        if t_steady is not None:
            ax.axvline(t_steady, color="grey", ls="--", lw=0.8)
        ax.grid(alpha=0.3)
        _time_axis(ax, t, log_time)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    steady = f"; steady at t = {t_steady:.4g}" if t_steady is not None else ""
    fig.suptitle(f"θ = {angle:g}°: surface velocity, flow rate, mean flowing "
                 f"depth and tail length{steady}", fontsize=10)
    fig.subplots_adjust(left=0.09, right=0.9, bottom=0.09, top=0.92, wspace=0.42,
                        hspace=0.12)
    return fig


def plot_run(sol, z: np.ndarray, out: Path, angle: float, t_steady: float | None = None,
             log_time: bool = True, fmt: str = "png", stop=None,
             written: list | None = None, figures: str = SUMMARY) -> list[str]:
    """The run's figures in ``out`` as ``fmt`` files: ``summary`` (Vs, Q, h and
    lambda in panels, SI units on the right, the steady time marked) and,
    with ``figures="all"``, one figure per observable and ``wall_profiles``
    (linear and semi-log).

    What a short or interrupted run cannot show is not drawn: the time
    series need two output times, the wall profiles a profile that has
    started to flow (at the key times reached, else at the last output
    time).  Returns a note for each thing not drawn.  ``stop()``, checked
    before each figure, ends the drawing when true; ``written`` gets the name
    of each figure once it is whole."""
    from .outputs import VARIABLES

    written = [] if written is None else written
    stop = stop or (lambda: False)
    notes: list[str] = []
    t = np.asarray(sol.t)
    labels = _LABELS
    si_units = {"Vs": "m/s", "Q": "mm²/s", "h": "mm", "lambda": "mm"}
    si_extra = {"Q": 1e6, "h": 1e3, "lambda": 1e3}      # m^2/s -> mm^2/s, m -> mm
    keys = [k for k in labels if k in sol.observables]
    if np.unique(t).size < 2:
        if keys:
            notes.append(f"the time series (one output time, t = {t[-1]:g})")
    else:
        if stop():
            return notes
        fig = _summary_figure(t, sol, keys, angle, t_steady, log_time)
        _save(fig, out, f"summary.{fmt}", fmt, written)
        for key in keys if figures == ALL else ():
            if key == "lambda":
                continue
            if stop():
                return notes
            fig, ax = _figure((5, 3.6))
            ax.plot(t, sol[key], "-")
            ax.set_ylabel(labels[key])
            _si_twin(ax, VARIABLES[key][1] * si_extra.get(key, 1.0), si_units[key])
            if t_steady is not None:
                ax.axvline(t_steady, color="grey", ls="--", lw=0.8)
            _time_axis(ax, t, log_time)
            ax.set_title(f"θ = {angle:g}°")
            ax.grid(alpha=0.3)
            fig.subplots_adjust(left=0.17, right=0.83, bottom=0.15, top=0.91)
            _save(fig, out, f"{key}.{fmt}", fmt, written)
    if figures != ALL or "V_wall" not in sol.observables or stop():
        return notes
    shown = [tp for tp in PROFILE_TIMES if np.any(np.abs(t - tp) <= 1e-9)]
    if not shown:                   # none of the key times reached: the last output time
        shown = [float(t[-1])]
    profiles = [np.asarray(sol["V_wall"][int(np.argmin(np.abs(t - tp)))], float) for tp in shown]
    if not any(np.any(v > 0) for v in profiles):
        notes.append(f"the wall profiles (still at rest at t = {shown[-1]:g})")
        return notes
    colours = _colours(len(shown))
    fig, (a1, a2) = _figure((9, 4), 1, 2)
    a2.set_xscale("log")
    _plain_ticks(a2.xaxis)
    for tp, v, colour in zip(shown, profiles, colours):
        a1.plot(v, z, color=colour, label=f"t = {tp:g}")
        if np.any(v > 0):
            a2.plot(np.where(v > 0, v, np.nan), z, color=colour, label=f"t = {tp:g}")
    for ax in (a1, a2):
        ax.invert_yaxis()
        ax.set_ylabel("z [d]")
        ax.grid(alpha=0.3)
    a1.set_xlabel("V_wall [√(g d)]")
    a2.set_xlabel("V_wall [√(g d)] (log)")
    if max(float(np.max(v)) for v in profiles) > 1e-6:
        a2.set_xlim(left=1e-6)
    a1.legend(fontsize=7, title="t [√(d/g)]", title_fontsize=7)
    fig.suptitle(f"wall velocity profiles, θ = {angle:g}°")
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.13, top=0.9, wspace=0.25)
    _save(fig, out, f"wall_profiles.{fmt}", fmt, written)
    return notes


def plot_sweep(series: dict, out: Path, log_time: bool = True, fmt: str = "png") -> None:
    """``series``: angle -> (t, Vs, Q, h) arrays; one figure per observable,
    the angles in a sequential colour map, SI units on the right."""
    from .outputs import VARIABLES

    names = {"Vs": (1, _LABELS["Vs"], 1.0, "m/s"), "Q": (2, _LABELS["Q"], 1e6, "mm²/s"),
             "h": (3, _LABELS["h"], 1e3, "mm")}
    angles = sorted(series)
    colours = _colours(len(angles))
    for key, (col, label, extra, si) in names.items():
        fig, ax = _figure((5.5, 4))
        for angle, colour in zip(angles, colours):
            data = series[angle]
            ax.plot(data[0], data[col], color=colour, label=f"{angle:g}°")
        ax.set_ylabel(label)
        _si_twin(ax, VARIABLES[key][1] * extra, si)
        t = np.concatenate([np.asarray(series[a][0]) for a in angles]) if angles else np.zeros(1)
        _time_axis(ax, np.unique(t), log_time)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, title="θ", title_fontsize=8)
        fig.subplots_adjust(left=0.15, right=0.84, bottom=0.13, top=0.96)
        _save(fig, out, f"sweep_{key}.{fmt}", fmt, [])
