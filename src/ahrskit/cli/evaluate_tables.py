"""The results document of ``ahrskit evaluate`` and its tables (Markdown, rich)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

#: The BROAD error metrics of a (trial, method), degrees.
METRIC_KEYS = ("total_deg", "heading_deg", "inclination_deg")


def summarize(
    per_trial: dict[str, dict[str, dict[str, Any]]], groups: dict[str, list[str]]
) -> dict[str, Any]:
    """The JSON document: ``{"trials": ..., "groups": ..., "mean": ...}`` (numbers only)."""
    from ahrskit.io.broad import group_means

    trials = {
        t: {m: {k: float(e[k]) for k in METRIC_KEYS} for m, e in res.items()}
        for t, res in per_trial.items()
    }
    methods = list(dict.fromkeys(m for res in trials.values() for m in res))
    by_group: dict[str, dict[str, dict[str, float]]] = {}
    mean: dict[str, dict[str, float]] = {}
    for m in methods:  # over the trials where m ran (all of them unless one failed)
        per_method = {t: trials[t][m] for t in trials if m in trials[t]}
        for group, means in group_means(per_method, groups).items():
            by_group.setdefault(group, {})[m] = means
        mean[m] = {k: sum(e[k] for e in per_method.values()) / len(per_method)
                   for k in METRIC_KEYS}
    return {"trials": trials, "groups": by_group, "mean": mean}


def markdown_table(doc: dict[str, Any]) -> str:
    """Per-trial and per-group tables (and the mean) in Markdown, the best method of each
    row in bold for each of total / heading / inclination."""
    methods = list(doc["mean"])
    n = len(doc["trials"])
    rows = [
        ("trial", list(doc["trials"].items())),
        ("group", [*doc["groups"].items(), (f"**mean ({n} trials)**", doc["mean"])]),
    ]
    blocks = []
    for label, entries in rows:
        lines = [
            f"| {label} | " + " | ".join(methods) + " |",
            "| --- | " + " | ".join("---:" for _ in methods) + " |",
        ]
        lines += [f"| {name} | {_marked_cells(values, methods)} |" for name, values in entries]
        blocks.append("\n".join(lines))
    blocks.append(
        "RMSE in degrees: total / heading / inclination (BROAD metrics); "
        "bold: the best of the row."
    )
    return "\n\n".join(blocks)


def _marked_cells(values: dict[str, dict[str, float]], methods: Sequence[str]) -> str:
    best = {
        k: min((values[m][k] for m in methods if m in values), default=None) for k in METRIC_KEYS
    }

    def number(m: str, k: str) -> str:
        text = f"{values[m][k]:.2f}"
        return f"**{text}**" if len(values) > 1 and text == f"{best[k]:.2f}" else text

    return " | ".join(
        " / ".join(number(m, k) for k in METRIC_KEYS) if m in values else "–" for m in methods
    )


def tuned_labels(doc: dict[str, Any], tuned: Sequence[str]) -> dict[str, Any]:
    """``doc`` with the methods run with a ``--params`` file shown as ``X (tuned)``."""

    def relabel(res: dict[str, Any]) -> dict[str, Any]:
        return {f"{m} (tuned)" if m in tuned else m: v for m, v in res.items()}

    return {**doc, "trials": {t: relabel(r) for t, r in doc["trials"].items()},
            "groups": {g: relabel(r) for g, r in doc["groups"].items()},
            "mean": relabel(doc["mean"])}


def print_tables(doc: dict[str, Any]) -> None:
    """Per-trial table and group means (rich) on stdout."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    table = Table(title="RMSE per trial (°)")
    for col in ("trial", "method", "total", "heading", "inclination"):
        table.add_column(col, justify="left" if col in ("trial", "method") else "right")
    for trial, res in doc["trials"].items():
        for i, (method, e) in enumerate(res.items()):
            table.add_row(trial if i == 0 else "", method, *(f"{e[k]:.3f}" for k in METRIC_KEYS))
    console.print(table)
    groups = Table(title="Mean RMSE per group (°)")
    for col in ("group", "method", "total", "heading", "inclination"):
        groups.add_column(col, justify="left" if col in ("group", "method") else "right")
    rows = [*doc["groups"].items(), (f"mean ({len(doc['trials'])} trials)", doc["mean"])]
    for group, res in rows:
        for i, (method, e) in enumerate(res.items()):
            groups.add_row(group if i == 0 else "", method, *(f"{e[k]:.3f}" for k in METRIC_KEYS))
    console.print(groups)
