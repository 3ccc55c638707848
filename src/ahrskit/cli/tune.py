r"""``ahrskit tune``: one parameter set for all given trials (BROAD's trial-agnostic TAGP).

The score of a parameter set is the mean over the trials of the total-error RMSE (°).
Search (deterministic, no random numbers): **coordinate search on a grid**. Each
parameter ``name=lo:hi[:log]`` gets a grid of ``--grid`` points between ``lo`` and ``hi``
(evenly spaced, or evenly in :math:`\log` with ``:log``). Starting from the method's
default (clipped into the range), one *iteration* visits the parameters in the order
given; for each, every grid value is scored with the other parameters fixed (all trials ×
values in parallel) and the best is kept. After an iteration without improvement (or one
that would only repeat scored points) the grids are refined: each new grid spans the two
neighbouring points of the current best. Scores are cached, so no parameter set is run
twice, and every counted iteration scores new points.

``--params FILE`` (a file of ``ahrskit noise`` or ``ahrskit tune``) gives the starting
point: its values of the searched parameters start the search, and its values of the others
stay fixed throughout (instead of the method's defaults); the output file holds both.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.cli.common import add_input_arguments, plain_text
from ahrskit.cli.evaluate import add_parallel_arguments, load_options_of, report_failures


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``tune``."""
    p = subparsers.add_parser(
        "tune",
        help="find one parameter set minimising the mean total RMSE over trials",
        description=plain_text(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("paths", nargs="+", metavar="PATH", help="trial files or folders of trials")
    p.add_argument("--method", required=True, help="method to tune")
    p.add_argument(
        "--param",
        action="append",
        required=True,
        metavar="name=lo:hi[:log]",
        help="parameter range (repeatable)",
    )
    p.add_argument(
        "--params",
        metavar="FILE",
        help="start from this parameter file of `ahrskit noise` or `ahrskit tune`",
    )
    p.add_argument("--iterations", type=int, default=3, help="coordinate sweeps (default 3)")
    p.add_argument("--grid", type=int, default=7, help="grid points per parameter (default 7)")
    p.add_argument("--out", default="best.json", help="output JSON (default best.json)")
    add_parallel_arguments(p)
    add_input_arguments(p)
    p.set_defaults(func=run)
    return p


@dataclass(frozen=True)
class Range:
    """Search range of one parameter."""

    name: str
    lo: float
    hi: float
    log: bool = False
    integer: bool = False

    def grid(self, lo: float, hi: float, points: int) -> list[float]:
        """``points`` values from ``lo`` to ``hi`` (geometric with ``log``)."""
        if self.log:
            values = np.geomspace(lo, hi, points)
        else:
            values = np.linspace(lo, hi, points)
        if self.integer:
            return sorted({round(v) for v in values})
        return [float(v) for v in values]


def parse_range(text: str, defaults: dict[str, Any], method: str) -> Range:
    """``name=lo:hi[:log]`` -> :class:`Range`; raise naming what is wrong."""
    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    if not sep or len(parts) not in (2, 3) or (len(parts) == 3 and parts[2] != "log"):
        raise ValueError(f"--param {text!r}: expected name=lo:hi or name=lo:hi:log")
    if name not in defaults:
        raise ValueError(
            f"--param {text!r}: method {method!r} has no parameter {name!r}; "
            f"valid: {', '.join(sorted(defaults))}"
        )
    default = defaults[name]
    if isinstance(default, bool) or not isinstance(default, int | float):
        raise ValueError(f"--param {text!r}: {name} is not numeric (default {default!r})")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"--param {text!r}: lo and hi must be numbers") from None
    log = len(parts) == 3
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"--param {text!r}: need finite lo < hi")
    if log and lo <= 0:
        raise ValueError(f"--param {text!r}: a log range needs lo > 0")
    return Range(name, lo, hi, log, integer=isinstance(default, int))


def coordinate_search(
    score: Callable[[list[dict[str, Any]]], list[float]],
    ranges: Sequence[Range],
    start: dict[str, Any],
    *,
    iterations: int,
    points: int,
    on_iteration: Callable[[int, dict[str, Any], float], None] | None = None,
) -> tuple[dict[str, Any], float, list[tuple[dict[str, Any], float]]]:
    """Deterministic coordinate search over grids (see the module docstring).

    Parameters
    ----------
    score : callable(list of parameter dicts) -> list of scores
        Scores a batch of candidates (lower is better); called once per coordinate.
    ranges : sequence of Range
        The parameters searched, in visiting order.
    start : dict
        Starting values (clipped into the ranges).
    iterations : int
        Number of sweeps over all parameters.
    points : int
        Grid points per parameter (>= 3).

    Returns
    -------
    best, best_score, history
        ``history`` lists every (candidate, score) scored, in order.
    """
    if points < 3:
        raise ValueError("--grid must be at least 3")
    cache: dict[tuple, float] = {}
    history: list[tuple[dict[str, Any], float]] = []

    def key(c: dict[str, Any]) -> tuple:
        return tuple(sorted((k, float(v)) for k, v in c.items()))

    def evaluate(cands: list[dict[str, Any]]) -> list[float]:
        todo = [c for c in {key(c): c for c in cands}.values() if key(c) not in cache]
        if todo:
            for c, s in zip(todo, score(todo), strict=True):
                cache[key(c)] = float(s)
                history.append((dict(c), float(s)))
        return [cache[key(c)] for c in cands]

    best = {r.name: min(max(start[r.name], r.lo), r.hi) for r in ranges}
    (best_score,) = evaluate([best])
    bounds = {r.name: (r.lo, r.hi) for r in ranges}

    def refine() -> bool:
        """Narrow each grid to the neighbours of the best point; False if nothing changed."""
        changed = False
        for r in ranges:
            lo, hi = bounds[r.name]
            values = r.grid(lo, hi, points)
            j = int(np.argmin([abs(v - best[r.name]) for v in values]))
            new = (values[max(j - 1, 0)], values[min(j + 1, len(values) - 1)])
            changed |= new != bounds[r.name] and new[0] < new[1]
            if new[0] < new[1]:
                bounds[r.name] = new
        return changed

    it = 0
    while it < iterations:
        improved = False
        scored_before = len(history)
        for r in ranges:
            lo, hi = bounds[r.name]
            values = r.grid(lo, hi, points)
            cands = [{**best, r.name: v} for v in values]
            scores = evaluate(cands)
            i = int(np.argmin(scores))
            if scores[i] < best_score:
                best, best_score, improved = cands[i], scores[i], True
        if len(history) == scored_before:  # a repeat of the last sweep: refine, don't count
            if not refine():
                break
            continue
        if not improved:
            refine()
        if on_iteration is not None:
            on_iteration(it, best, best_score)
        it += 1
    return best, best_score, history


def command_line(args) -> str:
    """The ``ahrskit tune`` command reproducing ``args``."""
    parts = ["ahrskit", "tune", *args.paths, "--method", args.method]
    for p in args.param:
        parts += ["--param", p]
    if getattr(args, "params", None):
        parts += ["--params", str(args.params)]
    parts += ["--iterations", str(args.iterations), "--grid", str(args.grid), "--out", args.out]
    return " ".join(shlex.quote(x) for x in parts)


def run(args) -> int:
    """Run ``ahrskit tune``."""
    from ahrskit.cli.evaluate import ProgressBar, executor_for, method_defaults
    from ahrskit.filters import get_method, make_params
    from ahrskit.io.loader import expand_paths
    from ahrskit.parallel import split_method

    if args.iterations < 1:
        raise ValueError("--iterations must be at least 1")
    paths = expand_paths(args.paths)
    name, preset = split_method(args.method)
    spec = get_method(name)
    defaults = method_defaults(args.method)
    ranges = [parse_range(t, defaults, args.method) for t in args.param]
    if len({r.name for r in ranges}) != len(ranges):
        raise ValueError("each parameter may be given once")
    base = starting_params(args.params, args.method) if args.params else {}
    make_params(spec, preset, **{**base, **{r.name: r.lo for r in ranges}})
    fixed = {k: v for k, v in base.items() if k not in {r.name for r in ranges}}

    # upper bound of tasks for the bar: start + iterations × params × grid, × trials
    total = (1 + args.iterations * len(ranges) * args.grid) * len(paths)
    scorer = TrialScorer(paths, args.method, args.jobs, load_options_of(args), fixed)
    with ProgressBar(True, total, f"tuning {args.method}") as advance, executor_for(args) as ex:
        scorer.executor, scorer.advance = ex, advance
        best, best_score, history = coordinate_search(
            scorer.score,
            ranges,
            {r.name: base.get(r.name, defaults[r.name]) for r in ranges},
            iterations=args.iterations,
            points=args.grid,
            on_iteration=lambda it, best, value: print(
                f"iteration {it + 1}: {value:.4f}° with {best}", file=sys.stderr
            ),
        )
    doc = {
        "method": args.method,
        "params": {**fixed, **best},
        "score_deg": best_score,
        "trials": [p.stem for p in scorer.paths],
        "command": command_line(args),
        "evaluations": len(history),
    }
    if scorer.failures:
        doc["failed"] = [{"item": f.name, "error": f.error} for f in scorer.failures]
    Path(args.out).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(doc, indent=2))
    return report_failures("tune", scorer.failures, scorer.tasks_run)


def starting_params(path: str | Path, method: str) -> dict[str, Any]:
    """The values for ``method`` (``NAME`` or ``NAME:PRESET``; the file's entry for the
    whole name, else for ``NAME``) in a parameter file of ``ahrskit noise`` or ``tune``."""
    from ahrskit.calibration.noise_params import params_for, read_params_file
    from ahrskit.parallel import split_method

    entries = read_params_file(path)
    return params_for(path, method if method in entries else split_method(method)[0])


class TrialScorer:
    """Mean total RMSE (°) of candidates over the trials, run as one batch per call.

    A trial that fails with the first candidate is dropped from the search (and reported);
    a candidate that fails on a trial later scores +inf. Local batches share the pool of
    :mod:`ahrskit.parallel` (started once for the whole search; its workers keep the trials
    they loaded). ``fixed``: values of the parameters not searched, given with every
    candidate.
    """

    def __init__(self, paths: Sequence[Path], method: str, jobs: int | None,
                 load_options: dict[str, Any] | None = None,
                 fixed: dict[str, Any] | None = None) -> None:
        self.paths, self.method, self.jobs = list(paths), method, jobs
        self.load_options, self.fixed = load_options, dict(fixed or {})
        self.executor: Any = None
        self.advance: Callable[[int, int | None], None] | None = None
        self.failures: list = []
        self.tasks_run = 0

    def score(self, cands: list[dict[str, Any]]) -> list[float]:
        """Mean total error of each candidate (+inf where a trial failed)."""
        from ahrskit.parallel import ItemFailure, evaluate_task, run_batch
        from ahrskit.parallel.tasks import FILE_BYTES_PER_SAMPLE

        tasks = [(str(p), self.method, {**self.fixed, **c}, False, self.load_options)
                 for c in cands for p in self.paths]
        offset, first = self.tasks_run, self.tasks_run == 0
        advance = self.advance
        res = run_batch(
            evaluate_task, tasks,
            names=[f"{p} [{self.method} {c}]" for p, _, c, *_ in tasks],
            sizes=[Path(p).stat().st_size // FILE_BYTES_PER_SAMPLE for p, *_ in tasks],
            method=self.method.partition(":")[0], jobs=self.jobs, executor=self.executor,
            progress=None if advance is None else (lambda d, _t: advance(offset + d, None)),
            result_bytes_per_sample=0,
        )  # fmt: skip
        self.tasks_run += len(tasks)
        failed = [r for r in res if isinstance(r, ItemFailure)]
        self.failures += failed
        if failed and first:  # drop the trials that fail with the starting point
            bad = {i % len(self.paths) for i, r in enumerate(res) if isinstance(r, ItemFailure)}
            if len(bad) == len(self.paths):
                raise ValueError("every trial failed:\n" + "\n".join(f"  {f}" for f in failed))
            res = [r for i, r in enumerate(res) if i % len(self.paths) not in bad]
            self.paths = [p for i, p in enumerate(self.paths) if i not in bad]
        totals = np.array(
            [np.inf if isinstance(r, ItemFailure) else r["total_deg"] for r in res]
        ).reshape(len(cands), len(self.paths))
        return list(totals.mean(axis=1))

