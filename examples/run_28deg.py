"""The 28 degree run on two backends, IDA and CVODE, through
``problems.granular.run``: Vs(t) of both in one plot (``vs_28deg.png``) and
their largest relative difference.

Usage: ``python examples/run_28deg.py [--quick] [--out DIR]``
(as the product's commands: a new folder ``run_28deg`` by default, ``-2``,
``-3``... if it exists; ``--out DIR`` a new or an empty folder; an existing
file is never replaced); ``--quick``
runs a coarse uniform grid to t = 5 instead of the default graded grid to
t = 200.  Both backends at rtol 1e-6, atol 1e-9."""
import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import problems.granular as granular  # noqa: E402


def main(quick: bool, out: Path) -> float:
    settings = dict(grid=(6, 30), t_end=5) if quick else {}
    runs = {backend: granular.run(angle=28, backend=backend, rtol=1e-6, atol=1e-9, **settings)
            for backend in ("ida", "cvode")}
    fig, ax = plt.subplots(figsize=(6, 4))
    for (backend, result), style in zip(runs.items(), ("-", "--")):
        sol = result.solution
        ax.plot(sol.t, sol["Vs"], style, label=f"{backend} ({sol.stats.n_steps} steps, "
                                        f"{sol.stats.wall_time:.1f} s)")
    ax.set(xlabel="t  [sqrt(d/g)]", ylabel="Vs  [sqrt(g d)]", title="28 deg: surface velocity")
    ax.legend()
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "vs_28deg.png", "xb") as fh:     # never a file this script did not write
        fig.savefig(fh, format="png", dpi=120)
    ida, cvode = runs["ida"].solution, runs["cvode"].solution
    assert np.array_equal(ida.t, cvode.t)
    late = ida.t >= 1.0                          # Vs starts from rest at t = 0
    rel = float(np.max(np.abs(ida["Vs"][late] - cvode["Vs"][late]) / np.abs(cvode["Vs"][late])))
    print(f"Vs({ida.t[-1]:g}) = {ida['Vs'][-1]:.6g} (ida), {cvode['Vs'][-1]:.6g} (cvode); "
          f"largest relative difference over t >= 1: {rel:.2e}")
    print(f"plot: {out / 'vs_28deg.png'}")
    return rel


if __name__ == "__main__":
    from problems.granular.app.output_folder import claim_out

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarse grid, t_end = 5")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder of the plot (default: a new folder run_28deg)")
    args = parser.parse_args()
    try:        # claimed before anything runs, by the product's own rules
        folder = claim_out(args.out, overwrite=False, default="run_28deg",
                           names=("vs_28deg.png",))
    except granular.InputError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    with folder:
        main(args.quick, folder.path)
