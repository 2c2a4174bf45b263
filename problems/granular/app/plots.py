"""PNG plots of one run and of a sweep (the paper's Fig. 2, 3 and 4(a))."""
from __future__ import annotations

from pathlib import Path

import numpy as np

PROFILE_TIMES = (0.5, 1, 2, 5, 10, 20, 40, 80, 150, 200)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _time_axis(ax, t, log_time: bool) -> None:
    """The time axis of a run's figure: logarithmic from its first output
    after 0 (a run from rest starts at t = 0) when at least two outputs are
    after 0, else linear."""
    ax.set_xlabel(r"$t$ [$\sqrt{d/g}$]")
    after = np.unique(t[t > 0])
    if log_time and after.size >= 2:
        ax.set_xscale("log")
        ax.set_xlim(after[0], after[-1])


def _si_twin(ax, scale: float, label: str) -> None:
    """A right-hand axis in SI units: the model's value times ``scale``."""
    twin = ax.secondary_yaxis("right", functions=(lambda v: v * scale, lambda v: v / scale))
    twin.set_ylabel(label, fontsize=8)
    twin.tick_params(labelsize=7)


def _save(fig, out: Path, name: str, fmt: str, written: list) -> None:
    """``fig`` as ``out/name``, whole or not at all (a run stopped while it
    is drawn leaves no partial figure and no temporary file)."""
    from ..atomic import replace_atomically

    try:
        replace_atomically(out / name, lambda tmp: fig.savefig(tmp, dpi=120, format=fmt))
    finally:
        _plt().close(fig)
    written.append(name)


_LABELS = {"Vs": r"$V_s$ [$\sqrt{gd}$]", "Q": r"$Q$ [$d\sqrt{gd}$]",
           "h": r"$\langle h\rangle$ [d]", "lambda": r"$\lambda$ [d]"}


def run_figures(observables, fmt: str = "png") -> list[str]:
    """The names of the figures :func:`plot_run` draws for a run with these
    observables."""
    keys = [k for k in _LABELS if k in observables]
    names = [f"summary.{fmt}"] + [f"{k}.{fmt}" for k in keys if k != "lambda"]
    return names + ([f"wall_profiles.{fmt}"] if "V_wall" in observables else [])


def plot_run(sol, z: np.ndarray, out: Path, angle: float, t_steady: float | None = None,
             log_time: bool = True, fmt: str = "png", stop=None,
             written: list | None = None) -> list[str]:
    """The run's figures in ``out`` as ``fmt`` files: ``summary`` (Vs, Q, h and
    lambda in panels, SI units on the right, the steady time marked), one
    figure per observable, and ``wall_profiles`` (linear and semi-log).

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
    plt = _plt()
    t = np.asarray(sol.t)
    labels = _LABELS
    si_units = {"Vs": "m/s", "Q": "mm$^2$/s", "h": "mm", "lambda": "mm"}
    si_extra = {"Q": 1e6, "h": 1e3, "lambda": 1e3}      # m^2/s -> mm^2/s, m -> mm
    keys = [k for k in labels if k in sol.observables]
    if np.unique(t).size < 2:
        if keys:
            notes.append(f"the time series (one output time, t = {t[-1]:g})")
    else:
        if stop():
            return notes
        fig, axes = plt.subplots(2, 2, figsize=(9, 6.5), sharex=True)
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
        fig.suptitle(rf"$\theta = {angle:g}^\circ$: surface velocity, flow rate, mean flowing "
                     rf"depth and tail length{steady}", fontsize=10)
        fig.tight_layout()
        _save(fig, out, f"summary.{fmt}", fmt, written)
        for key in keys:
            if key == "lambda":
                continue
            if stop():
                return notes
            fig, ax = plt.subplots(figsize=(5, 3.6))
            ax.plot(t, sol[key], "-")
            ax.set_ylabel(labels[key])
            _si_twin(ax, VARIABLES[key][1] * si_extra.get(key, 1.0), si_units[key])
            if t_steady is not None:
                ax.axvline(t_steady, color="grey", ls="--", lw=0.8)
            _time_axis(ax, t, log_time)
            ax.set_title(rf"$\theta = {angle:g}^\circ$")
            ax.grid(alpha=0.3)
            fig.tight_layout()
            _save(fig, out, f"{key}.{fmt}", fmt, written)
    if "V_wall" not in sol.observables or stop():
        return notes
    shown = [tp for tp in PROFILE_TIMES if np.any(np.abs(t - tp) <= 1e-9)]
    if not shown:                   # none of the key times reached: the last output time
        shown = [float(t[-1])]
    profiles = [np.asarray(sol["V_wall"][int(np.argmin(np.abs(t - tp)))], float) for tp in shown]
    if not any(np.any(v > 0) for v in profiles):
        notes.append(f"the wall profiles (still at rest at t = {shown[-1]:g})")
        return notes
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(shown), 1)))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 4))
    a2.set_xscale("log")
    for tp, v, colour in zip(shown, profiles, colours):
        a1.plot(v, z, color=colour, label=f"t = {tp:g}")
        if np.any(v > 0):
            a2.plot(np.where(v > 0, v, np.nan), z, color=colour, label=f"t = {tp:g}")
    for ax in (a1, a2):
        ax.invert_yaxis()
        ax.set_ylabel("z [d]")
        ax.grid(alpha=0.3)
    a1.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$]")
    a2.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$] (log)")
    if max(float(np.max(v)) for v in profiles) > 1e-6:
        a2.set_xlim(left=1e-6)
    a1.legend(fontsize=7, title=r"$t$ [$\sqrt{d/g}$]", title_fontsize=7)
    fig.suptitle(rf"wall velocity profiles, $\theta = {angle:g}^\circ$")
    fig.tight_layout()
    _save(fig, out, f"wall_profiles.{fmt}", fmt, written)
    return notes


def plot_sweep(series: dict, out: Path, log_time: bool = True, fmt: str = "png") -> None:
    """``series``: angle -> (t, Vs, Q, h) arrays; one figure per observable,
    the angles in a sequential colour map, SI units on the right."""
    from .outputs import VARIABLES

    plt = _plt()
    names = {"Vs": (1, r"$V_s$ [$\sqrt{gd}$]", 1.0, "m/s"),
             "Q": (2, r"$Q$ [$d\sqrt{gd}$]", 1e6, "mm$^2$/s"),
             "h": (3, r"$\langle h\rangle$ [d]", 1e3, "mm")}
    angles = sorted(series)
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(angles), 1)))
    for key, (col, label, extra, si) in names.items():
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for angle, colour in zip(angles, colours):
            data = series[angle]
            ax.plot(data[0], data[col], color=colour, label=rf"{angle:g}$^\circ$")
        ax.set_ylabel(label)
        _si_twin(ax, VARIABLES[key][1] * extra, si)
        t = np.concatenate([np.asarray(series[a][0]) for a in angles]) if angles else np.zeros(1)
        _time_axis(ax, np.unique(t), log_time)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, title=r"$\theta$", title_fontsize=8)
        fig.tight_layout()
        _save(fig, out, f"sweep_{key}.{fmt}", fmt, [])
