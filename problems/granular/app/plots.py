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


def plot_run(sol, z: np.ndarray, out: Path, angle: float) -> None:
    plt = _plt()
    labels = {"Vs": r"$V_s$ [$\sqrt{gd}$]", "Q": r"$Q$ [$d\sqrt{gd}$]", "h": r"$\langle h\rangle$ [d]"}
    for key, label in labels.items():
        if key not in sol.observables:
            continue
        fig, ax = plt.subplots(figsize=(5, 3.6))
        ax.plot(sol.t, sol[key], "-")
        ax.set_xlabel(r"$t$ [$\sqrt{d/g}$]")
        ax.set_ylabel(label)
        ax.set_title(rf"$\theta = {angle:g}^\circ$")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / f"{key}.png", dpi=120)
        plt.close(fig)
    if "V_wall" not in sol.observables:
        return
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 4))
    for tp in PROFILE_TIMES:
        j = int(np.argmin(np.abs(sol.t - tp)))
        if abs(sol.t[j] - tp) > 1e-9:
            continue
        v = sol["V_wall"][j]
        a1.plot(v, z, label=f"t={tp:g}")
        a2.semilogx(np.where(v > 0, v, np.nan), z, label=f"t={tp:g}")
    for ax in (a1, a2):
        ax.invert_yaxis()
        ax.set_ylabel("z [d]")
        ax.grid(alpha=0.3)
    a1.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$]")
    a2.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$] (log)")
    a2.set_xlim(left=1e-6)
    a1.legend(fontsize=7)
    fig.suptitle(rf"wall velocity profiles, $\theta = {angle:g}^\circ$")
    fig.tight_layout()
    fig.savefig(out / "wall_profiles.png", dpi=120)
    plt.close(fig)


def plot_sweep(series: dict, out: Path) -> None:
    """``series``: angle -> (t, Vs, Q, h) arrays."""
    plt = _plt()
    names = {"Vs": (1, r"$V_s$ [$\sqrt{gd}$]"), "Q": (2, r"$Q$ [$d\sqrt{gd}$]"),
             "h": (3, r"$\langle h\rangle$ [d]")}
    for key, (col, label) in names.items():
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for angle in sorted(series):
            data = series[angle]
            ax.plot(data[0], data[col], label=rf"{angle:g}$^\circ$")
        ax.set_xlabel(r"$t$ [$\sqrt{d/g}$]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"sweep_{key}.png", dpi=120)
        plt.close(fig)
