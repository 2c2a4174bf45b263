"""The paper's figures from :mod:`problems.granular.studies.reproduce` runs, each with
a CSV holding exactly what is plotted.  Axes are dimensionless (d, sqrt(d/g),
sqrt(g d)) on the bottom and left, SI (mm, s, m/s) on the top and right."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..model.params import GRAIN_DIAMETER_M, TIME_UNIT_S, VELOCITY_UNIT_M_S
from .reproduce import FIG2A_ANGLE, FIG2A_TIMES, FIG2B, FIG2C, FIG3_ANGLES, FIG4_ANGLES, FIG5

MM = GRAIN_DIAMETER_M * 1e3                       # one d in mm
FLOW_RATE_UNIT = GRAIN_DIAMETER_M * VELOCITY_UNIT_M_S   # d sqrt(g d) in m^2/s
T_SHOWN = 200.0


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _si_axes(ax, x_scale=None, x_label=None, y_scale=None, y_label=None) -> None:
    if x_scale:
        sec = ax.secondary_xaxis("top", functions=(lambda v: v * x_scale, lambda v: v / x_scale))
        sec.set_xlabel(x_label, fontsize=8)
    if y_scale:
        sec = ax.secondary_yaxis("right", functions=(lambda v: v * y_scale, lambda v: v / y_scale))
        sec.set_ylabel(y_label, fontsize=8)


def _write(path: Path, header, rows) -> None:
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        wr.writerows(rows)


def _index(sol, t) -> int:
    j = int(np.argmin(np.abs(sol.t - t)))
    if abs(sol.t[j] - t) > 1e-6:
        raise ValueError(f"no output at t = {t}")
    return j


def wall_profiles(run, times, name: str, title: str, out: Path) -> None:
    """Fig. 2: V_wall(z) at ``times``, linear and semi-log (the inset)."""
    plt = _plt()
    sol, z = run.solution, run.system.grid.z_centres
    fig, (lin, log) = plt.subplots(1, 2, figsize=(10, 4.6))
    rows = []
    for t in times:
        w = sol["V_wall"][_index(sol, t)]
        lin.plot(w, z, lw=0.9)
        log.semilogx(np.where(w > 0, w, np.nan), z, lw=0.9)
        rows += [[f"{t:.6g}", f"{t * TIME_UNIT_S:.6g}", f"{zk:.6g}", f"{zk * MM:.6g}",
                  f"{wk:.6e}", f"{wk * VELOCITY_UNIT_M_S:.6e}"] for zk, wk in zip(z, w)]
    _write(out / f"{name}.csv", ["t", "t_s", "z", "z_mm", "V_wall", "V_wall_m_s"], rows)
    vmax = float(np.max(sol["V_wall"][[_index(sol, t) for t in times]]))
    for ax in (lin, log):
        ax.set_ylim(min(z[-1], 3.0 * run.params.flowing_depth_estimate), 0)
        ax.set_ylabel(r"$z$ [d]")
        ax.grid(alpha=0.3)
        _si_axes(ax, VELOCITY_UNIT_M_S, "V [m/s]", MM, "z [mm]")
    lin.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$]")
    log.set_xlabel(r"$V_{wall}$ [$\sqrt{gd}$] (log)")
    log.set_xlim(1e-6 * vmax, 2 * vmax)
    if len(times) <= 8:
        lin.legend([rf"$t = {t:g}$" for t in times], fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=120)
    plt.close(fig)


def time_series(runs, angles, keys, name: str, out: Path, labels, si) -> None:
    """Fig. 3 and 4: ``keys`` against t (t <= 200) for ``angles``."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(keys), figsize=(5.2 * len(keys), 4.2))
    rows = []
    for a in angles:
        sol = runs[a].solution
        m = sol.t <= T_SHOWN
        for ax, key in zip(axes, keys):
            ax.plot(sol.t[m], sol[key][m], label=rf"{a:g}$^\circ$")
        rows += [[f"{a:g}", f"{t:.6g}", f"{t * TIME_UNIT_S:.6g}"]
                 + [f"{sol[k][j]:.6e}" for k in keys]
                 + [f"{sol[k][j] * si[k][0]:.6e}" for k in keys]
                 for j, t in enumerate(sol.t) if t <= T_SHOWN]
    _write(out / f"{name}.csv", ["angle_deg", "t", "t_s", *keys,
                                 *(f"{k}_{si[k][1]}" for k in keys)], rows)
    for ax, key in zip(axes, keys):
        ax.set_xlabel(r"$t$ [$\sqrt{d/g}$]")
        ax.set_ylabel(labels[key])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        _si_axes(ax, TIME_UNIT_S, "t [s]", si[key][0], f"{key} [{si[key][2]}]")
    if "lambda" in keys:
        ax = axes[list(keys).index("lambda")]
        inset = ax.inset_axes([0.55, 0.55, 0.4, 0.35])
        for a in angles:
            sol = runs[a].solution
            m = (sol.t <= T_SHOWN) & (sol.t > 0)
            inset.plot(sol.t[m], sol["h"][m] / sol["lambda"][m])
        inset.set_title(r"$\langle h\rangle/\lambda$", fontsize=7)
        inset.tick_params(labelsize=6)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=120)
    plt.close(fig)


def velocity_field(run, times, out: Path) -> None:
    """Fig. 5: V(y, z) over the full width (the half channel mirrored: the
    model is symmetric, tested) with the flowing/static frontier."""
    plt = _plt()
    g = run.system.grid
    y_half, z = g.y_centres, g.z_centres
    y = np.concatenate([-y_half[::-1], y_half])
    fig, axes = plt.subplots(1, len(times), figsize=(4.2 * len(times), 4.8), sharey=True,
                             constrained_layout=True)
    rows, front_rows = [], []
    vmax = max(float(np.max(run.fields[t])) for t in times)
    depth = min(z[-1], 2.0 * run.params.flowing_depth_estimate)
    for ax, t in zip(axes, times):
        half = run.fields[t].reshape(g.nz, g.ny)
        field = np.concatenate([half[:, ::-1], half], axis=1)
        front_half = run.system.observables(t, run.fields[t])["z_front"]
        front = np.concatenate([front_half[::-1], front_half])
        mesh = ax.pcolormesh(y, z, field, shading="nearest", vmin=0, vmax=vmax, cmap="viridis")
        ax.plot(y, front, "w-", lw=1.5)
        ax.set_ylim(depth, 0)
        ax.set_xlabel(r"$y$ [d]")
        ax.set_title(rf"$t = {t:g}$ ({t * TIME_UNIT_S:.2f} s)", fontsize=9)
        _si_axes(ax, MM, "y [mm]")
        rows += [[f"{t:g}", f"{yk:.6g}", f"{zk:.6g}", f"{field[i, j]:.6e}"]
                 for i, zk in enumerate(z) for j, yk in enumerate(y)]
        front_rows += [[f"{t:g}", f"{yk:.6g}", f"{fk:.6g}"] for yk, fk in zip(y, front)]
    axes[0].set_ylabel(r"$z$ [d]")
    fig.colorbar(mesh, ax=list(axes), label=r"$V$ [$\sqrt{gd}$]", shrink=0.85)
    fig.suptitle(rf"velocity field, $\theta = {run.params.angle_deg:g}^\circ$ "
                 "(white: flowing/static frontier, $|\\dot\\gamma| = 10^{-3}$)", fontsize=10)
    fig.savefig(out / "fig5_field.png", dpi=120)
    plt.close(fig)
    _write(out / "fig5_field.csv", ["t", "y", "z", "V"], rows)
    _write(out / "fig5_frontier.csv", ["t", "y", "z_front"], front_rows)


LABELS = {"Vs": r"$V_s$ [$\sqrt{gd}$]", "Q": r"$Q$ [$d\sqrt{gd}$]",
          "h": r"$\langle h\rangle$ [d]", "lambda": r"$\lambda$ [d]"}
#: key -> (SI factor, column suffix, axis unit)
SI = {"Vs": (VELOCITY_UNIT_M_S, "m_s", "m/s"), "Q": (FLOW_RATE_UNIT, "m2_s", "m²/s"),
      "h": (MM, "mm", "mm"), "lambda": (MM, "mm", "mm")}


def all_figures(runs, out: Path) -> list[str]:
    wall_profiles(runs[FIG2A_ANGLE], FIG2A_TIMES, "fig2a_wall_profiles",
                  rf"Fig. 2(a): $\theta = {FIG2A_ANGLE:g}^\circ$, every 30 ms from 0 to 1.8 s", out)
    wall_profiles(runs[FIG2B[0]], FIG2B[1], "fig2b_wall_profiles",
                  rf"Fig. 2(b): $\theta = {FIG2B[0]:g}^\circ$", out)
    wall_profiles(runs[FIG2C[0]], FIG2C[1], "fig2c_wall_profiles",
                  rf"Fig. 2(c): $\theta = {FIG2C[0]:g}^\circ$", out)
    time_series(runs, FIG3_ANGLES, ("Vs", "Q"), "fig3_Vs_Q", out, LABELS, SI)
    time_series(runs, FIG4_ANGLES, ("h", "lambda"), "fig4_h_lambda", out, LABELS, SI)
    velocity_field(runs[FIG5[0]], FIG5[1], out)
    return ["fig2a_wall_profiles", "fig2b_wall_profiles", "fig2c_wall_profiles", "fig3_Vs_Q",
            "fig4_h_lambda", "fig5_field"]
