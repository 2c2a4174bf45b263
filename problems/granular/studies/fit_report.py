"""What a fit reports: the estimates with their covariance, what the data
cannot tell apart, and its output folder (``fit.json``, ``residuals.csv``,
``fit.png``, ``evaluations.jsonl``) under the rules every command's folder
follows (:mod:`..app.output_folder`).

Units: model units throughout (angles in degrees, t in sqrt(d/g), Vs in
sqrt(g d), Q in d sqrt(g d)); residuals are normalised by sigma."""
from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..atomic import replace_atomically, write_text_atomically
from ..errors import InputError

#: Parameters whose |correlation| exceeds this, or a J^T J whose condition
#: number exceeds IDENTIFIABLE_CONDITION, are reported as not told apart.
CORRELATION_LIMIT = 0.95
IDENTIFIABLE_CONDITION = 1e8
FIT_RECORD = "fit.json"
FIT_FIGURE = "fit.png"
RESIDUALS = "residuals.csv"
#: Every file a fit writes into its folder (``--overwrite`` and ``--resume``
#: may replace these and only these), with their temporary names.
FIT_FILES = (FIT_RECORD, RESIDUALS, FIT_FIGURE, "evaluations.jsonl",
             f".{FIT_RECORD}.tmp", f".{RESIDUALS}.tmp", f".{FIT_FIGURE}.tmp")


@dataclasses.dataclass
class FitResult:
    """A fit's outcome: ``parameters`` {name: {"value", "std_error"}}, the
    covariance and correlation (in the order of ``names``), chi2, dof, the
    iterations, the fit's record (what ``fit.json`` holds) and the folder."""

    names: tuple
    x: np.ndarray
    std_error: np.ndarray
    covariance: np.ndarray
    correlation: np.ndarray
    chi2: float
    dof: int
    iterations: int
    record: dict
    model_values: np.ndarray
    out: Path | None = None

    @property
    def parameters(self) -> dict:
        return {n: {"value": float(v), "std_error": float(s)}
                for n, v, s in zip(self.names, self.x, self.std_error)}


def covariance(jac: np.ndarray, chi2: float, dof: int, weighted: bool):
    """Covariance of the estimates from the Jacobian of the normalised
    residuals at the optimum: ``(J^T J)^-1`` (the pseudo-inverse through
    the SVD, so that a near-singular J still gives numbers), scaled by
    ``chi2 / dof`` when the data gave no sigma.  Returns the covariance, the
    singular values of J with its columns scaled to unit norm, and the right
    singular vectors (the least determined combination last)."""
    norms = np.linalg.norm(jac, axis=0)
    norms[norms == 0] = 1.0
    u, s, vt = np.linalg.svd(jac / norms, full_matrices=False)
    inv = np.where(s > s[0] * 1e-12, 1.0 / np.maximum(s, 1e-300) ** 2, 0.0) if s.size else s
    cov = (vt.T * inv) @ vt / np.outer(norms, norms)
    if not weighted and dof > 0:
        cov = cov * (chi2 / dof)
    return cov, s, vt


def identifiability(names, corr: np.ndarray, singular: np.ndarray, vt: np.ndarray,
                    limit: float, condition_limit: float) -> dict:
    """Which parameters the data cannot tell apart: pairs with |correlation|
    above ``limit``, and whether J^T J is near singular (its condition
    number, the ratio of the squared singular values of the column-scaled
    J, above ``condition_limit``; then the least determined combination)."""
    pairs = [{"params": [a, b], "correlation": float(corr[i, j])}
             for i, a in enumerate(names) for j, b in enumerate(names)
             if i < j and abs(corr[i, j]) > limit]
    cond = (float((singular[0] / singular[-1]) ** 2) if singular.size and singular[-1] > 0
            else math.inf)
    out = {"correlated_pairs": pairs, "jtj_condition": cond,
           "near_singular": bool(cond > condition_limit),
           "rule": f"|correlation| > {limit:g}, or cond(J^T J) > {condition_limit:g} "
                   f"(J with unit-norm columns)"}
    if len(names) > 1:
        out["least_determined_combination"] = {n: float(v) for n, v in zip(names, vt[-1])}
    out["identifiable"] = not pairs and not out["near_singular"]
    return out


def summarise(result, model, data, model_values, inputs, solver, iterations, verdicts):
    """The :class:`.fit.FitResult` of a finished ``least_squares``."""
    from ..app.provenance import provenance
    import scipy

    names = model.names
    r = (model_values - data.values) / data.sigmas
    chi2 = float(r @ r)
    dof = len(r) - len(names)
    cov, singular, vt = covariance(np.asarray(result.jac, float), chi2, dof, data.weighted)
    std = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = cov / np.outer(std, std)
    ident = identifiability(names, corr, singular, vt, CORRELATION_LIMIT, IDENTIFIABLE_CONDITION)
    at_bound = [n for n, x, lo, hi in zip(names, result.x, *inputs["bounds"])
                if result.active_mask[names.index(n)] != 0]
    record = {
        "status": "done", "converged": bool(result.success), "message": result.message,
        "parameters": {n: {"value": float(v), "std_error": float(s)}
                       for n, v, s in zip(names, result.x, std)},
        "covariance": cov.tolist(), "correlation": corr.tolist(), "order": list(names),
        "identifiability": ident, "at_bounds": at_bound,
        "chi2": chi2, "dof": dof, "reduced_chi2": chi2 / dof if dof > 0 else None,
        "sigma_given": data.weighted,
        "covariance_scaled_by_reduced_chi2": not data.weighted,
        "iterations": len(iterations), "function_evaluations": int(result.nfev),
        "jacobian_evaluations": int(result.njev or 0), "runs": model.runs,
        "runs_replayed": model.replayed, "history": iterations,
        "solver": solver, "verdicts_at_optimum": verdicts,
        "not_steady_at_optimum": ([theta for (theta, _), v in zip(data.groups(), verdicts)
                                   if v.startswith("still evolving")]
                                  if data.layout == "steady" else []),
        "inputs": inputs, "versions": {**provenance(), "scipy": scipy.__version__,
                                       "numpy": np.__version__},
    }
    return FitResult(tuple(names), np.asarray(result.x, float), std, cov, corr, chi2, dof,
                     len(iterations), record, model_values)


def residual_rows(data, model_values) -> str:
    """``residuals.csv``: per point its line in the data file, observable,
    theta, t, width, data, model, sigma and (model - data) / sigma."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["line", "observable", "theta", "t", "W", "data", "model", "sigma",
                "normalised_residual"])
    for p, m in zip(data.points, model_values):
        w.writerow([p.line, p.observable, f"{p.theta:.10g}", "" if p.t is None else f"{p.t:.10g}",
                    "" if p.width is None else f"{p.width:.10g}", f"{p.value:.10g}",
                    f"{m:.10g}", f"{p.sigma:.10g}", f"{(m - p.value) / p.sigma:.6g}"])
    return buf.getvalue()


def draw(data, model_values, path: Path, title: str) -> None:
    """Data (with sigma as error bars) against the fitted model: Q against
    theta for steady data, Vs and Q against t per angle for time series."""
    from ..app.plots import _colours, _figure

    if data.layout == "steady":
        fig, ax = _figure((6, 4))
        theta = np.array([p.theta for p in data.points])
        order = np.argsort(theta)
        ax.errorbar(theta, data.values, yerr=data.sigmas if data.weighted else None, fmt="o",
                    color="k", label="data", capsize=3)
        ax.plot(theta[order], model_values[order], "s-", color="C3", mfc="none",
                label="fitted model")
        ax.set_xlabel("theta (deg)")
        ax.set_ylabel("steady Q (d sqrt(g d))")
        ax.legend()
    else:
        observables = [k for k in ("Vs", "Q") if any(p.observable == k for p in data.points)]
        fig, axes = _figure((6 * len(observables), 4), 1, len(observables))
        axes = np.atleast_1d(axes)
        angles = sorted({p.theta for p in data.points})
        colours = _colours(len(angles))
        for ax, k in zip(axes, observables):
            for a, c in zip(angles, colours):
                idx = [i for i, p in enumerate(data.points) if p.observable == k and p.theta == a]
                t = np.array([data.points[i].t for i in idx])
                o = np.argsort(t)
                ax.errorbar(t, data.values[idx], yerr=data.sigmas[idx] if data.weighted
                            else None, fmt="o", ms=3, color=c, label=f"{a:g} deg")
                ax.plot(t[o], model_values[idx][o], "-", color=c)
            ax.set_xlabel("t (sqrt(d/g))")
            ax.set_ylabel(f"{k} ({'sqrt(g d)' if k == 'Vs' else 'd sqrt(g d)'})")
            ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    replace_atomically(path, lambda p: fig.savefig(p, format="png", dpi=110))


class FitFolder:
    """A fit's output folder, claimed as every command claims its own
    (:func:`..app.output_folder.claim_out`), its record ``fit.json`` written
    first and kept up to date after every iteration."""

    def __init__(self, held, command, inputs, previous=None) -> None:
        self.held, self.path = held, held.path
        self.command, self.inputs = list(command), inputs
        self.previous = previous            # the interrupted fit's record when resumed
        self.executor = None                # where this invocation's runs go, in words

    @classmethod
    def open(cls, out, *, overwrite: bool, resume: bool, inputs: dict, command,
             default=None, executor: str | None = None) -> "FitFolder":
        from ..app.output_folder import OutputFolder, claim_out, resolve_text

        if resume:
            if out is None:
                raise InputError("--resume continues the fit in --out DIR: allowed with --out")
            out = resolve_text(out, "--out")
            previous = _resumable(out, inputs)
            held = OutputFolder(out, overwrite=True, names=FIT_FILES, record=FIT_RECORD).claim()
            folder = cls(held, previous.get("command", command), inputs, previous)
            folder.resumed_by, folder.executor = list(command), executor
            return folder
        held = claim_out(None if out is None else resolve_text(out, "--out"),
                         overwrite=overwrite, default=default or "fit", names=FIT_FILES,
                         record=FIT_RECORD)
        try:
            held.clear_known()
            folder = cls(held, command, inputs)
            folder.resumed_by, folder.executor = None, executor
            folder.write_progress([], None, status="running")
        except BaseException:
            held.release()
            raise
        return folder

    def _record(self, **extra) -> dict:
        from ..app.output_folder import record_of
        from ..app.outputs import _now

        files = [FIT_RECORD, "evaluations.jsonl", RESIDUALS, FIT_FIGURE]
        rec = record_of(self.command, files, inputs=self.inputs, written=_now(), **extra)
        if self.resumed_by:
            rec["resumed_by"] = self.resumed_by
        if self.executor is not None:
            rec["executor"] = self.executor
        return rec

    def write_progress(self, iterations, solver, status: str, reason: str | None = None) -> None:
        """``fit.json`` with the iterations so far: ``status`` running,
        interrupted or failed (then ``reason`` says why)."""
        extra = {} if reason is None else {"reason": reason}
        text = json.dumps(self._record(status=status, history=iterations, solver=solver,
                                       **extra), indent=2, default=float)
        write_text_atomically(self.path / FIT_RECORD, text + "\n")

    def write_final(self, fitted, data) -> None:
        write_text_atomically(self.path / RESIDUALS, residual_rows(data, fitted.model_values))
        shown = ", ".join(f"{n} = {v['value']:.5g} +- {v['std_error']:.2g}"
                          for n, v in fitted.parameters.items())
        draw(data, fitted.model_values, self.path / FIT_FIGURE, shown)
        rec = self._record(**{k: v for k, v in fitted.record.items() if k != "inputs"})
        write_text_atomically(self.path / FIT_RECORD,
                              json.dumps(rec, indent=2, default=float) + "\n")

    def release(self) -> None:
        self.held.release()


def _resumable(out: Path, inputs: dict) -> dict:
    """The record of the interrupted fit in ``out``, checked: a fit's
    ``fit.json``, not finished, with the same data and options."""
    path = out / FIT_RECORD
    try:
        previous = json.loads(path.read_text())
    except (OSError, ValueError):
        raise InputError(f"--resume: {path} is not a fit's record: allowed --out a folder "
                         f"of an interrupted fit") from None
    if not isinstance(previous, dict) or "inputs" not in previous:
        raise InputError(f"--resume: {path} is not a fit's record: allowed --out a folder "
                         f"of an interrupted fit")
    if previous.get("status") == "done":
        raise InputError(f"--resume: the fit in {out} is finished: allowed a folder of an "
                         f"interrupted fit (its fit.json holds the result)")
    now = json.loads(json.dumps(inputs, default=float))
    for key in sorted(set(now) | set(previous["inputs"])):
        if now.get(key) != previous["inputs"].get(key):
            raise InputError(f"--resume: {key} differs from the interrupted fit's "
                             f"({previous['inputs'].get(key)!r} there, {now.get(key)!r} now): "
                             f"allowed the same data and options")
    return previous


def say_result(fitted, out=None, stream=None) -> None:
    """The printed result (on ``stream``, default stdout): one line per
    parameter, chi2, what cannot be told apart, the runs not steady."""
    stream = sys.stdout if stream is None else stream
    rec = fitted.record
    for n, v in fitted.parameters.items():
        print(f"{n} = {v['value']:.6g} +- {v['std_error']:.2g}", file=stream)
    print(f"chi2 = {rec['chi2']:.4g} for {rec['dof']} degrees of freedom; "
          f"{rec['iterations']} iterations, {rec['runs']} runs", file=stream)
    ident = rec["identifiability"]
    for pair in ident["correlated_pairs"]:
        print(f"not told apart by the data: {' and '.join(pair['params'])} (correlation "
              f"{pair['correlation']:+.3f})", file=stream)
    if ident["near_singular"] and not ident["correlated_pairs"]:
        print(f"not told apart by the data: J^T J is near singular (condition "
              f"{ident['jtj_condition']:.2g})", file=stream)
    if rec.get("not_steady_at_optimum"):
        print(f"not steady at t_end: {', '.join(f'{a:g}' for a in rec['not_steady_at_optimum'])} "
              f"deg (Q there is the value at t_end; a longer --t-end reaches the steady state)",
              file=stream)
    if out is not None:
        print(f"outputs in {out}", file=stream)
