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
    after 0 (a run from rest starts at t = 0), or linear."""
    ax.set_xlabel(r"$t$ [$\sqrt{d/g}$]")
    if log_time and np.any(t > 0):
        ax.set_xscale("log")
        ax.set_xlim(t[t > 0][0], t[-1])


def _si_twin(ax, scale: float, label: str) -> None:
    """A right-hand axis in SI units: the model's value times ``scale``."""
    twin = ax.secondary_yaxis("right", functions=(lambda v: v * scale, lambda v: v / scale))
    twin.set_ylabel(label, fontsize=8)
    twin.tick_params(labelsize=7)


def plot_run(sol, z: np.ndarray, out: Path, angle: float, t_steady: float | None = None,
             log_time: bool = True, fmt: str = "png") -> None:
    """The run's figures in ``out`` as ``fmt`` files: ``summary`` (Vs, Q, h and
    lambda in panels, SI units on the right, the steady time marked), one
    figure per observable, and ``wall_profiles`` (linear and semi-log)."""
    from .outputs import VARIABLES

    plt = _plt()
    t = np.asarray(sol.t)
    labels = {"Vs": r"$V_s$ [$\sqrt{gd}$]", "Q": r"$Q$ [$d\sqrt{gd}$]",
              "h": r"$\langle h\rangle$ [d]", "lambda": r"$\lambda$ [d]"}
    si_units = {"Vs": "m/s", "Q": "mm$^2$/s", "h": "mm", "lambda": "mm"}
    si_extra = {"Q": 1e6, "h": 1e3, "lambda": 1e3}      # m^2/s -> mm^2/s, m -> mm
    keys = [k for k in labels if k in sol.observables]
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
    fig.savefig(out / f"summary.{fmt}", dpi=120)
    plt.close(fig)
    for key in keys:
        if key == "lambda":
            continue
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
        fig.savefig(out / f"{key}.{fmt}", dpi=120)
        plt.close(fig)
    if "V_wall" not in sol.observables:
        return
    shown = [tp for tp in PROFILE_TIMES if np.any(np.abs(t - tp) <= 1e-9)]
    colours = plt.cm.viridis(np.linspace(0.0, 0.9, max(len(shown), 1)))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 4))
    for tp, colour in zip(shown, colours):
        v = sol["V_wall"][int(np.argmin(np.abs(t - tp)))]
        a1.plot(v, z, color=colour, label=f"t = {tp:g}")
        a2.semilogx(np.where(v > 0, v, np.nan), z, color=colour, label=f"t = {tp:g}")
    for ax in (a1, a2):
        ax.invert_yaxis()
        ax.set_ylabel("z [d]")
        ax.grid(alpha=0.3)
    a1.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$]")
    a2.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$] (log)")
    a2.set_xlim(left=1e-6)
    a1.legend(fontsize=7, title=r"$t$ [$\sqrt{d/g}$]", title_fontsize=7)
    fig.suptitle(rf"wall velocity profiles, $\theta = {angle:g}^\circ$")
    fig.tight_layout()
    fig.savefig(out / f"wall_profiles.{fmt}", dpi=120)
    plt.close(fig)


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
        fig.savefig(out / f"sweep_{key}.{fmt}", dpi=120)
        plt.close(fig)
