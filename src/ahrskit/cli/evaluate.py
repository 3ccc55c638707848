"""``ahrskit evaluate``: BROAD errors of methods on recorded trials with a reference.

For every trial (files, or every .hdf5/.mat of a folder, sorted) and method, the method
runs through ``ahrskit.estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method=M,
**params)`` and the BROAD RMSEs (total, heading, inclination, in degrees, over the
``movement`` samples) are reported per trial, per group of ``trials.json`` (found next to
the trials) and as the mean over all given trials.

A method may name a preset: ``--method paper-ekf:paper`` runs ``paper-ekf`` with its
``paper`` preset (overrides then read ``--param paper-ekf:paper.name=value``).
Default methods: paper-ekf and every built-in (non-peer) method that loads.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ahrskit.cli.common import (
    add_input_arguments,
    add_method_arguments,
    parse_column_map,
    plain_text,
)
from ahrskit.cli.evaluate_tables import (
    markdown_table,
    print_tables,
    summarize,
    tuned_labels,
)


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``evaluate``."""
    p = subparsers.add_parser(
        "evaluate",
        help="BROAD errors of methods on trials with a reference orientation",
        description=plain_text(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("paths", nargs="+", metavar="PATH", help="trial files or folders of trials")
    add_method_arguments(p, many=True)
    p.add_argument(
        "--params",
        action="append",
        default=[],
        metavar="FILE",
        help="parameter set saved by `ahrskit tune` (adds its method; repeatable)",
    )
    out = p.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print the results as JSON only")
    out.add_argument(
        "--markdown", action="store_true", help="print group means and the mean as Markdown"
    )
    p.add_argument("--save", metavar="FILE", help="also write the JSON document to FILE")
    p.add_argument(
        "--calibration",
        metavar="JSON",
        help="calibration (ahrskit calibrate's JSON) applied to every trial before fusion",
    )
    p.add_argument("--plot", metavar="DIR", help="write error-over-time and bar-chart figures")
    p.add_argument("--trials-json", metavar="FILE", help="BROAD trials.json (default: beside)")
    add_parallel_arguments(p)
    add_input_arguments(p)
    p.set_defaults(func=run)
    return p


def add_parallel_arguments(p: argparse.ArgumentParser) -> None:
    """``--jobs N`` (local processes) and ``--dask ADDRESS`` (a Dask scheduler)."""
    p.add_argument(
        "--jobs",
        type=parse_jobs,
        default=None,
        metavar="N",
        help="processes computing (default auto: a loop when the work is small, "
        "else all cores; 1: no worker processes)",
    )
    p.add_argument(
        "--dask", metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS (tcp://host:port)"
    )


def parse_jobs(text: str) -> int | None:
    """``--jobs``: a positive integer or ``auto`` (None)."""
    if text.strip().lower() == "auto":
        return None
    try:
        jobs = int(text)
    except ValueError:
        jobs = 0
    if jobs < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer or auto; got {text!r}")
    return jobs


def executor_for(args):
    """Context manager giving the Executor of ``--dask`` (or None: local processes)."""
    import contextlib

    from ahrskit.parallel import dask_executor

    return dask_executor(args.dask) if args.dask else contextlib.nullcontext(None)


# ------------------------------------------------------------------ parameter handling


def parse_value(text: str, default: Any) -> Any:
    """``text`` as the type of ``default`` (bool, int, float, None-able), else JSON or str."""
    low = text.strip().lower()
    if isinstance(default, bool) or low in ("true", "false"):
        if low in ("true", "1", "yes", "on"):
            return True
        if low in ("false", "0", "no", "off"):
            return False
        raise ValueError(f"expected true/false; got {text!r}")
    if low in ("none", "null"):
        return None
    try:
        value = json.loads(text)
    except json.JSONDecodeError:
        return text
    if isinstance(default, float) and isinstance(value, int):
        return float(value)
    if isinstance(default, int) and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def method_defaults(method: str) -> dict[str, Any]:
    """Parameter values of ``method`` (``NAME``: its default preset; ``NAME:PRESET``)."""
    from ahrskit.filters import get_method, make_params
    from ahrskit.parallel import split_method

    name, preset = split_method(method)
    return dataclasses.asdict(make_params(get_method(name), preset))


def parse_param_overrides(items: Sequence[str], methods: Sequence[str]) -> dict[str, dict]:
    """``["M.name=value", ...]`` -> ``{M: {name: value}}``; raise on unknown M or name."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        method, dot, name = key.rpartition(".")
        if not sep or not dot or not method or not name:
            raise ValueError(f"--param {item!r}: expected M.name=value, e.g. vqf.tau_acc_s=2.0")
        if method not in methods:
            raise ValueError(f"--param {item!r}: method {method!r} is not evaluated")
        defaults = method_defaults(method)
        if name not in defaults:
            raise ValueError(
                f"--param {item!r}: method {method!r} has no parameter {name!r}; "
                f"valid: {', '.join(sorted(defaults))}"
            )
        out.setdefault(method, {})[name] = parse_value(text, defaults[name])
    return out


def read_params_file(path: str | Path) -> tuple[str, dict[str, Any]]:
    """(method, params) of the first entry of a file of ``ahrskit tune`` or ``ahrskit noise``."""
    from ahrskit.calibration.noise_params import read_params_file as read_entries

    method, params = next(iter(read_entries(path).items()))
    return method, params


def params_file_entries(path: str | Path, wanted: Sequence[str]) -> dict[str, dict[str, Any]]:
    """The entries of a parameter file for the ``wanted`` methods (its first entry when none
    of them is in it, or when none is wanted)."""
    from ahrskit.calibration.noise_params import read_params_file as read_entries

    entries = read_entries(path)
    chosen = {m: v for m, v in entries.items() if m in wanted}
    if chosen:
        return chosen
    method, values = next(iter(entries.items()))
    return {method: values}


def default_methods() -> list[str]:
    """paper-ekf and every built-in (non-peer) ahrskit method that can be loaded."""
    from ahrskit.filters import METHOD_MODULES, get_method

    names = ["paper-ekf"]
    for name, module in METHOD_MODULES.items():
        if name in names or module.startswith("ahrskit.peers"):
            continue
        try:
            get_method(name)
        except (ImportError, ValueError) as exc:
            print(f"ahrskit evaluate: skipping method {name!r}: {exc}", file=sys.stderr)
            continue
        names.append(name)
    return names


def resolve_methods(args) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """Method list and per-method parameters from ``--method``, ``--params``, ``--param``."""
    from ahrskit.filters import get_method, make_params
    from ahrskit.parallel import split_method

    methods = list(dict.fromkeys(args.methods or []))
    params: dict[str, dict[str, Any]] = {}
    for file in args.params:
        for method, values in params_file_entries(file, methods).items():
            if method not in methods:
                methods.append(method)
            params.setdefault(method, {}).update(values)
    if not methods:
        methods = default_methods()
    for method, values in parse_param_overrides(args.param, methods).items():
        params.setdefault(method, {}).update(values)
    for method in methods:  # validate now, not in a worker
        name, preset = split_method(method)
        make_params(get_method(name), preset, **params.get(method, {}))
    return methods, params


# ------------------------------------------------------------------ evaluation


def evaluate_trials(
    paths: Sequence[Path],
    methods: Sequence[str],
    params: dict[str, dict[str, Any]],
    *,
    want_series: bool = False,
    jobs: int | None = None,
    executor=None,
    progress: bool = True,
    load_options: dict[str, Any] | None = None,
) -> tuple[dict[str, dict[str, dict[str, Any]]], list]:
    """``({trial: {method: errors}}, failures)`` for every (trial, method), in parallel.

    A (trial, method) that raises is left out of the results and listed in ``failures``
    (:class:`ahrskit.parallel.ItemFailure`, named ``trial file [method]``).
    """
    from ahrskit.parallel import ItemFailure, evaluate_task, run_batch
    from ahrskit.parallel.tasks import FILE_BYTES_PER_SAMPLE

    stems = [p.stem for p in paths]
    if len(set(stems)) != len(stems):
        raise ValueError(f"two trials share a name: {sorted(stems)}")
    tasks = [(str(p), m, params.get(m, {}), want_series, load_options)
             for p in paths for m in methods]
    with ProgressBar(progress, len(tasks), "evaluating") as advance:
        results = run_batch(
            evaluate_task, tasks,
            names=[f"{p} [{m}]" for p, m, *_ in tasks],
            sizes=[_file_size(p) // FILE_BYTES_PER_SAMPLE for p, *_ in tasks],
            method=[m.partition(":")[0] for _, m, *_ in tasks],
            jobs=jobs, executor=executor, progress=advance,
            result_bytes_per_sample=100 if want_series else 0,
        )  # fmt: skip
    out: dict[str, dict[str, dict[str, Any]]] = {}
    failures = []
    for (path, method, *_), res in zip(tasks, results, strict=True):
        if isinstance(res, ItemFailure):
            failures.append(res)
        else:
            out.setdefault(Path(path).stem, {})[method] = res
    return out, failures


def load_options_of(args) -> dict[str, Any] | None:
    """``--map``/``--strict`` as keywords of :func:`ahrskit.io.load` (None: the defaults)."""
    columns = parse_column_map(getattr(args, "map", None) or [])
    strict = bool(getattr(args, "strict", False))
    return {"columns": columns, "strict": strict} if columns or strict else None


def _file_size(path: str) -> int:
    try:
        return Path(path).stat().st_size
    except OSError:
        return 0


class ProgressBar:
    """A rich progress bar on stderr (or nothing); yields ``advance(done, total)``."""

    def __init__(self, enabled: bool, total: int, label: str) -> None:
        self.enabled, self.total, self.label = enabled, total, label
        self._bar: Any = None

    def __enter__(self):
        if not self.enabled:
            return lambda done, total: None
        from rich.console import Console
        from rich.progress import Progress

        # no refresh thread (redrawn on each step): a process with one thread can fork
        bar = self._bar = Progress(console=Console(stderr=True), transient=True,
                                   auto_refresh=False)
        bar.start()
        task = bar.add_task(self.label, total=self.total)

        def advance(done: int, total: int | None) -> None:
            bar.update(task, completed=done, total=total)
            bar.refresh()

        return advance

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()


def write_plots(directory: Path, per_trial: dict, doc: dict[str, Any]) -> list[Path]:
    """Error-over-time per trial and a bar chart per group (and of the mean)."""
    from ahrskit.plots import plot_error_series, plot_group_bars

    directory.mkdir(parents=True, exist_ok=True)
    files = []
    for trial, res in per_trial.items():
        t_s = next(iter(res.values()))["t_s"]
        series = {m: e["series"] for m, e in res.items()}
        diagnostics = {m: e.get("diagnostics", {}) for m, e in res.items()}
        files.append(plot_error_series(directory / f"{trial}_errors.png", t_s, series, trial,
                                       diagnostics))
    for group, means in doc["groups"].items():
        files.append(plot_group_bars(directory / f"group_{group}.png", means, group))
    files.append(plot_group_bars(directory / "mean.png", doc["mean"], "mean over trials"))
    return files


def load_groups(paths: Sequence[Path], trials_json: str | None) -> dict[str, list[str]]:
    """Trial -> groups from ``--trials-json`` or the ``trials.json`` beside the trials."""
    from ahrskit.io.broad import find_trials_json, load_trial_groups

    found = Path(trials_json) if trials_json else find_trials_json(list(paths))
    return {} if found is None else load_trial_groups(found)


def run(args) -> int:
    """Run ``ahrskit evaluate``."""
    from ahrskit.io.loader import expand_paths

    paths = expand_paths(args.paths)
    methods, params = resolve_methods(args)
    if args.calibration:
        from ahrskit.calibration import as_calibration

        as_calibration(args.calibration)  # a bad file fails here, not in a worker
        for method in methods:
            params.setdefault(method, {})["calibration"] = str(Path(args.calibration).resolve())
    groups = load_groups(paths, args.trials_json)
    with executor_for(args) as executor:
        per_trial, failures = evaluate_trials(
            paths, methods, params, want_series=bool(args.plot), jobs=args.jobs,
            executor=executor, load_options=load_options_of(args),
        )
    if not per_trial:
        raise ValueError("every trial failed:\n" + "\n".join(f"  {f}" for f in failures))
    doc = summarize(per_trial, groups)
    if failures:
        doc["failed"] = [{"item": f.name, "error": f.error} for f in failures]
    tuned = sorted({m for file in args.params
                    for m in params_file_entries(file, args.methods or [])})
    if tuned:
        doc["tuned"] = tuned
    if args.save:
        Path(args.save).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    if args.json:
        print(json.dumps(doc, indent=2))
    elif args.markdown:
        print(markdown_table(tuned_labels(doc, tuned)))
    else:
        print_tables(tuned_labels(doc, tuned))
    if args.plot:
        files = write_plots(Path(args.plot), per_trial, doc)
        print(f"wrote {len(files)} figures to {args.plot}", file=sys.stderr)
    return report_failures("evaluate", failures, len(paths) * len(methods))


def report_failures(command: str, failures: Sequence, total: int) -> int:
    """Name each failed item on stderr; the exit code (1 if any failed, else 0)."""
    if not failures:
        return 0
    print(f"ahrskit {command}: {len(failures)} of {total} failed (the others are kept):",
          file=sys.stderr)
    for f in failures:
        print(f"  {f}", file=sys.stderr)
    return 1
