"""``granular-flow reproduce``: every simulation result of the paper (Jop,
Forterre & Pouliquen), figure by figure, from the model, with a data file per
figure and ``paper_claims.md``, which tests each statement the paper makes
about the model against a number from these runs.

One run per angle from rest to :data:`T_END` (long enough for every angle
with a steady state to reach 95 % of it), on the ODE form under IDA; then the
steady state itself by Newton from the last state.  The figures show
``t <= 200`` as the paper does (Fig. 2(a) to 1.8 s = 245 sqrt(d/g)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import mol

from ..model.channel import GranularChannel
from ..model.params import TIME_UNIT_S, ChannelParams
from ..app.config import RunConfig
from ..app.runner import output_times, run

FIG3_ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2)
FIG4_ANGLES = (26.1, 28.0, 31.2)
FIG2A_ANGLE = 28.0
#: Fig. 2(a): a profile every 30 ms from 0 to 1.8 s.
FIG2A_TIMES = tuple(k * 0.030 / TIME_UNIT_S for k in range(61))
FIG2B = (26.1, (1.2, 15.1, 166.1))
FIG2C = (32.15, (2.3, 7.5, 24.2, 77.8, 175.0))
FIG5 = (26.1, (1.5, 13.4, 200.0))
ANGLES = tuple(sorted(set(FIG3_ANGLES) | {FIG2B[0], FIG2C[0]}))
T_END = 2000.0
#: Grids: the default graded grid (None), or a uniform spacing in d; --quick 1 d.
DEFAULT_SPACING_D = None
QUICK_SPACING_D = 1.0


def scene(angle: float, spacing: float | None) -> ChannelParams:
    """The paper's scene at ``angle``: the default graded grid, or a uniform
    one of the given spacing in d."""
    base = ChannelParams(angle)
    if spacing is None:
        return base
    return base.with_(ny=max(2, math.ceil(base.width / 2 / spacing - 1e-9)),
                      nz=max(3, math.ceil(base.H / spacing - 1e-9)))


def times_for(angle: float) -> np.ndarray:
    extra = list(FIG2A_TIMES) if angle == FIG2A_ANGLE else []
    for a, ts in (FIG2B, FIG2C, FIG5):
        if a == angle:
            extra += list(ts)
    return np.unique(np.round(np.concatenate([output_times(T_END), extra]), 12))


class _Keep(mol.LastState):
    """Observer: the last state (``u``), and the states at ``wanted`` times."""

    def __init__(self, wanted) -> None:
        self.wanted = {round(float(t), 9) for t in wanted}
        self.fields: dict[float, np.ndarray] = {}

    def on_output(self, t, u, obs) -> bool:
        super().on_output(t, u, obs)
        if round(float(t), 9) in self.wanted:
            self.fields[float(t)] = np.array(u)
        return False


@dataclass
class AngleRun:
    """One angle: its scene, the solution, the steady state and what the
    figures need."""

    params: ChannelParams
    system: GranularChannel
    solution: mol.Solution
    steady: dict | None               # observables of the steady state (Newton), if any
    steady_converged: bool
    fields: dict = field(default_factory=dict)   # t -> cell field (Fig. 5 angle only)


def run_angle(angle: float, spacing: float | None, backend: str = "ida", rtol: float = 1e-6,
              atol: float = 1e-10) -> AngleRun:
    params = scene(angle, spacing)
    keep = _Keep(FIG5[1] if angle == FIG5[0] else ())
    ran = run(RunConfig.of(params, backend=backend, rtol=rtol, atol=atol,
                           times=times_for(angle), reduce=False), observers=[keep])
    system, sol = ran.system, ran.solution
    steady, converged = None, False
    if sol.success and params.has_steady_state:
        result = mol.steady_state(system, keep.u)
        converged = result.converged
        if converged:
            steady = system.observables(0.0, result.u)
    return AngleRun(params, system, sol, steady, converged, keep.fields)


def run_all(spacing: float | None, backend: str = "ida", progress=None) -> dict[float, AngleRun]:
    runs = {}
    for angle in ANGLES:
        runs[angle] = run_angle(angle, spacing, backend)
        if progress:
            progress(angle, runs[angle])
    return runs


# -------------------------------------------------------------------- claims
def first_time_reaching(t, x, level) -> float:
    """First output time with ``x >= level`` (nan if never)."""
    hit = np.flatnonzero(np.asarray(x) >= level)
    return float(t[hit[0]]) if hit.size else math.nan


def value_at(sol, key, t) -> float:
    j = int(np.argmin(np.abs(sol.t - t)))
    return float(sol[key][j])


def tail_depths(w, z, vs, level) -> float:
    """Shallowest depth where the wall profile falls below ``level * vs``
    (linear between rows; nan if it never does)."""
    below = np.flatnonzero(w < level * vs)
    if below.size == 0:
        return math.nan
    k = below[0]
    if k == 0:
        return float(z[0])
    a, b = w[k - 1] - level * vs, w[k] - level * vs
    return float(z[k - 1] + (z[k] - z[k - 1]) * a / (a - b))


#: Distance over which an exponential tail of the measured length 2 d falls
#: from 1e-2 Vs to 1e-6 Vs: 2 ln(1e4) d.
EXPONENTIAL_TAIL_DROP = 2.0 * math.log(1e4)


def claims(runs: dict[float, AngleRun]) -> list[dict]:
    """Each statement of the paper about the model, the numbers that test it
    and whether it holds (criteria stated in each entry)."""
    out = []
    steady_angles = [a for a in ANGLES if runs[a].steady is not None]

    # 1. Vs and Q increase and saturate.
    rows, ok = [], True
    for a in ANGLES:
        r = runs[a]
        sol = r.solution
        drops = {k: _largest_drop(sol[k]) for k in ("Vs", "Q")}
        gap = {k: abs(sol[k][-1] - r.steady[k]) / r.steady[k] for k in ("Vs", "Q")} \
            if r.steady else {"Vs": math.nan, "Q": math.nan}
        good = all(d <= 1e-6 for d in drops.values()) and all(g < 0.01 for g in gap.values())
        ok &= good
        rows.append(f"{a:g} deg: largest decrease between outputs, relative to the maximum, "
                    f"Vs {drops['Vs']:.1e}, Q {drops['Q']:.1e}; at t = {sol.t[-1]:g} within "
                    f"{gap['Vs']:.1e} (Vs) and "
                    f"{gap['Q']:.1e} (Q) of the steady state")
    out.append({"claim": "Vs and Q increase and saturate when the steady regime is reached",
                "criterion": "no decrease between outputs beyond 1e-6 of the maximum, and "
                             f"within 1 % of the steady state (Newton) at t = {T_END:g}",
                "numbers": rows, "holds": ok})

    # 2. Higher angle: higher acceleration, steady state later.
    acc = {a: value_at(runs[a].solution, "Vs", 1.0) for a in ANGLES}
    t95 = {a: {k: first_time_reaching(runs[a].solution.t, runs[a].solution[k],
                                      0.95 * runs[a].steady[k]) for k in ("Vs", "Q")}
           for a in steady_angles}
    inc = lambda xs: all(y > x for x, y in zip(xs, xs[1:]))  # noqa: E731
    out.append({"claim": "when increasing the inclination the acceleration is higher",
                "criterion": "mean acceleration over the first time unit, Vs(1)/1, increases "
                             "with the angle",
                "numbers": [f"{a:g} deg: {acc[a]:.4f} sqrt(g/d)" for a in ANGLES],
                "holds": inc([acc[a] for a in ANGLES])})
    out.append({"claim": "... but it takes longer to reach the steady state (Vs and Q)",
                "criterion": "time to reach 95 % of the steady value increases with the angle",
                "numbers": [f"{a:g} deg: t95(Vs) = {t95[a]['Vs']:.4g}, t95(Q) = {t95[a]['Q']:.4g} "
                            f"sqrt(d/g) ({t95[a]['Vs'] * TIME_UNIT_S:.2f} s, "
                            f"{t95[a]['Q'] * TIME_UNIT_S:.2f} s)" for a in steady_angles],
                "holds": inc([t95[a]["Vs"] for a in steady_angles])
                and inc([t95[a]["Q"] for a in steady_angles])})

    # 3. A finite layer flows at once; 4. <h> increases with time.
    first = {a: (float(runs[a].solution.t[1]), float(runs[a].solution["h"][1])) for a in ANGLES}
    out.append({"claim": "at t = 0 a finite layer of material starts flowing (<h> starts from "
                         "a non-zero value)",
                "criterion": "<h> > 0 at the first output time",
                "numbers": [f"{a:g} deg: <h>({first[a][0]:g}) = {first[a][1]:.3f} d"
                            for a in ANGLES],
                "holds": all(h > 0 for _, h in first.values())})
    rows, ok = [], True
    for a in ANGLES:
        sol = runs[a].solution
        h, t = sol["h"][1:], sol.t[1:]
        drop = _largest_drop(h)
        k = int(np.argmax(h))
        ok &= drop <= 1e-6
        rows.append(f"{a:g} deg: <h> from {h[0]:.3f} d (t = {t[0]:g}) to its maximum {h[k]:.3f} d "
                    f"at t = {t[k]:.4g}, then {h[-1]:.3f} d at t = {t[-1]:g}; largest decrease "
                    f"between outputs {drop:.1e} of the maximum")
    out.append({"claim": "<h> increases with time",
                "criterion": "no decrease of <h> between outputs (t > 0) beyond 1e-6 of its maximum",
                "numbers": rows, "holds": ok})

    # 5. Finite depth, no exponential tail.
    rows, ok = [], True
    for a in ANGLES:
        r = runs[a]
        w, z = r.solution["V_wall"][-1], r.system.grid.z_centres
        vs = r.solution["Vs"][-1]
        z2, z6 = tail_depths(w, z, vs, 1e-2), tail_depths(w, z, vs, 1e-6)
        drop = z6 - z2
        good = math.isfinite(z6) and drop < EXPONENTIAL_TAIL_DROP
        ok &= good
        rows.append(f"{a:g} deg (t = {r.solution.t[-1]:g}): V_wall < 1e-6 Vs below z = {z6:.2f} d "
                    f"(H = {r.params.H:g} d); from 1e-2 Vs to 1e-6 Vs in {drop:.2f} d")
    out.append({"claim": "in the model the velocity goes to zero at a finite depth, whereas the "
                         "experiments show an exponential tail",
                "criterion": f"V_wall falls below 1e-6 Vs above the bottom, and from 1e-2 Vs to "
                             f"1e-6 Vs in less than the {EXPONENTIAL_TAIL_DROP:.1f} d an "
                             f"exponential tail of the measured length 2 d would take",
                "numbers": rows, "holds": ok})

    # 6. <h>/lambda per angle.
    rows, ok = [], True
    for a in FIG4_ANGLES:
        sol = runs[a].solution
        ratio = sol["h"] / sol["lambda"]
        sel = np.isfinite(ratio) & (sol.t > 0)
        if sel.any():
            rows.append(f"{a:g} deg: <h>/lambda from {np.min(ratio[sel]):.2f} to "
                        f"{np.max(ratio[sel]):.2f} ({int(sel.sum())} of {sol.t.size - 1} "
                        f"outputs have a fitted lambda); lambda from "
                        f"{np.nanmin(sol['lambda'][sel]):.2f} to {np.nanmax(sol['lambda'][sel]):.2f} d")
            ok &= bool(np.min(ratio[sel]) > 1)
        else:
            rows.append(f"{a:g} deg: no output has enough rows in the tail band for lambda")
            ok = False
    out.append({"claim": "the model's profile is not exponential (<h>/lambda = 1 for a pure "
                         "exponential); the model does not capture the tail of length 2 d",
                "criterion": "<h>/lambda > 1 wherever lambda can be fitted",
                "numbers": rows, "holds": ok})

    # 7. Steady Vs, Q, <h> against the width-averaged flowing-depth estimate.
    # Where the whole width is static, |tau_xz|/P <= |tau|/P <= mu_s at every y,
    # so the width average tan(theta) - mu_w z / W is <= mu_s there: z >= z_c.
    # The deepest point of the frontier therefore cannot lie above z_c.
    rows, ok = [], True
    for a in steady_angles:
        r = runs[a]
        zc = r.params.flowing_depth_estimate
        front = np.asarray(r.steady["z_front"])
        ok &= bool(np.max(front) >= zc)
        rows.append(f"{a:g} deg: steady Vs = {r.steady['Vs']:.4g}, Q = {r.steady['Q']:.4g}, "
                    f"<h> = {r.steady['h']:.3g} d; z_c = {zc:.3g} d; frontier depth "
                    f"{np.min(front):.3g} d (wall) to {np.max(front):.3g} d (deepest), "
                    f"{np.mean(front):.3g} d on average over the width "
                    f"({np.mean(front) / zc:.2f} z_c); <h> = {r.steady['h'] / zc:.3f} z_c")
    out.append({"claim": "the wall friction localises the steady flow: the stress ratio falls "
                         "with depth and the material stops at a critical depth, estimated by the "
                         "width-averaged balance as z_c = W (tan theta - mu_s) / mu_w",
                "criterion": "the deepest point of the steady frontier (|gdot| < 1e-3) is at or "
                             "below z_c, which the width-averaged force balance requires",
                "numbers": rows, "holds": ok})
    return out


def _largest_drop(x) -> float:
    """Largest decrease between consecutive values, relative to the maximum
    (0 for a non-decreasing series)."""
    x = np.asarray(x, float)
    return float(max(0.0, -np.min(np.diff(x))) / np.max(np.abs(x)))


def claims_markdown(items: list[dict], header: str) -> str:
    lines = [f"# The paper's claims about the model, tested\n\n{header}\n",
             "| # | claim (the paper) | criterion | holds |", "|---|---|---|---|"]
    for j, c in enumerate(items, 1):
        lines.append(f"| {j} | {c['claim']} | {c['criterion']} | "
                     f"{'yes' if c['holds'] else '**no**'} |")
    for j, c in enumerate(items, 1):
        lines.append(f"\n## {j}. {c['claim']}\n\n{'Holds' if c['holds'] else 'Does not hold'}: "
                     f"{c['criterion']}.\n")
        lines += [f"- {row}" for row in c["numbers"]]
    return "\n".join(lines) + "\n"
