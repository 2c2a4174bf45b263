"""Global error per unit rtol of every adaptive backend on two linear
problems with exact semi-discrete solutions (problems.verification.tolerance):

    .venv/bin/python benchmarks/tolerance_meaning.py [--rtols 1e-4 1e-6 1e-8]

Prints a Markdown table: per problem and method, ``max |u - u_exact| / rtol``
at each rtol (steps in brackets) and the geometric mean over the rtols, and
per problem the ratio of the largest to the smallest geometric mean.  This
is the table of docs/numerics.md, "What rtol means".
"""
from __future__ import annotations

import argparse
import math
import warnings

from problems.verification.tolerance import METHODS, PROBLEMS, RTOLS, error_per_rtol


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rtols", type=float, nargs="+", default=list(RTOLS))
    args = parser.parse_args()
    warnings.simplefilter("ignore")          # scipy's notes on tight tolerances
    head = " | ".join(f"rtol {r:g}" for r in args.rtols)
    print(f"| problem | method | {head} | geometric mean |")
    print("|---|---|" + "---|" * len(args.rtols) + "---|")
    for problem in PROBLEMS:
        means = {}
        for label in METHODS:
            runs = [error_per_rtol(problem, label, r) for r in args.rtols]
            means[label] = math.exp(sum(math.log(e) for e, _ in runs) / len(runs))
            cells = " | ".join(f"{e:.3g} ({s})" for e, s in runs)
            print(f"| {problem} | {label} | {cells} | {means[label]:.3g} |", flush=True)
        spread = max(means.values()) / min(means.values())
        print(f"| {problem} | largest / smallest mean | " + " | " * len(args.rtols)
              + f"{spread:.2f} |")


if __name__ == "__main__":
    main()
