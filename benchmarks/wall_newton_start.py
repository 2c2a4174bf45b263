"""Newton iterations of the wall closure per face from three starts: the
kernel's predictor (what the right-hand side uses), a root 1e-3 off (what a
warm start from an earlier call gives at best), the bracket's midpoint; on
the wall faces of the default grid at 28 deg, at t = 0.5, 5 and 50.

    .venv/bin/python benchmarks/wall_newton_start.py
"""
from __future__ import annotations

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.model import kernels


def iterations(args, face_args, start, use) -> np.ndarray:
    """Fewest ``max_iters`` that converge, per face."""
    a1 = face_args[0]
    out = np.empty(a1.size, int)
    for j in range(a1.size):
        one = [x[j:j + 1] for x in face_args]
        out[j] = next(k for k in range(1, 101)
                      if kernels.wall_newton(*one, *args, start[j:j + 1], use, k)[-1] < 0)
    return out


def main() -> None:
    ch = GranularChannel(ChannelParams(28.0))
    p = ch.params
    sol = mol.solve(ch, np.array([0.0, 0.5, 5.0, 50.0]), method="ida", keep_fields=True)
    args = (p.mu_w, p.eps, *ch._stress_args)
    print("| t | predictor | root 1e-3 off | midpoint |  (mean / max iterations per face)")
    print("|---|---|---|---|")
    for t, u in zip(sol.t[1:], sol.fields[1:]):
        a1 = ch._Gn_wall @ u
        face_args = (a1, ch._Gt_wall @ u, np.ascontiguousarray(ch.P_face[ch.sl_wall]),
                     ch.wall_c, np.zeros_like(a1))
        w = kernels.wall_newton(*face_args, *args, a1, False, 100)[0]
        cells = [iterations(args, face_args, s, use) for s, use in
                 ((a1, False), (w * (1 + 1e-3), True), (-0.5 * a1 / ch.wall_c, True))]
        print(f"| {t:g} | " + " | ".join(f"{c.mean():.1f} / {c.max()}" for c in cells) + " |")


if __name__ == "__main__":
    main()
