"""benchmarks/run.py --quick --json runs end to end and reports every field (no timing checks)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BATCH_FIELDS = {"method", "samples", "api_samples_per_s", "kernel_samples_per_s",
                "api_overhead_ns_per_sample", "peak_numpy_bytes", "peak_bytes_per_sample"}
STREAM_FIELDS = {"method", "calls", "estimator_update_us", "stream_update_us"}
STARTUP_FIELDS = {"method", "run", "empty_cache_before", "process_s", "import_s",
                  "first_estimate_s", "first_update_s", "max_rss_mb"}


def test_quick_benchmark_reports_every_field(tmp_path):
    out = tmp_path / "bench.json"
    table = tmp_path / "bench.md"
    subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "run.py"), "--quick", "--max-n", "2000",
         "--json", str(out), "--markdown", str(table), "--out", str(tmp_path)],
        check=True, capture_output=True, text=True, timeout=120,
    )
    res = json.loads(out.read_text())
    assert set(res) >= {"machine", "config", "data", "batch", "peers_direct", "batch_contest",
                        "stream", "scaling", "startup", "goals", "elapsed_s"}
    assert {"cpu", "cores", "load_avg_1_5_15", "load_avg_1_5_15_end", "versions"} <= set(
        res["machine"])
    assert res["data"]["n"] == 2000
    batch = {r["method"]: r for r in res["batch"]}
    assert BATCH_FIELDS <= set(batch["paper-ekf"]) and BATCH_FIELDS <= set(batch["paper-ekf-6d"])
    assert all(r["api_samples_per_s"] > 0 for r in batch.values() if "api_samples_per_s" in r)
    # every method has a row (timed, skipped with a reason, or its error recorded)
    assert all({"skipped", "error", "api_samples_per_s"} & set(r) for r in res["batch"])
    stream = {r["method"]: r for r in res["stream"]}
    assert STREAM_FIELDS <= set(stream["paper-ekf"])
    assert all(STARTUP_FIELDS <= set(r) for r in res["startup"])
    assert [r["run"] for r in res["startup"]] == ["first", "second"]
    scaling = res["scaling"]
    assert scaling["ns"] == [1000]
    assert len(scaling["methods"]["paper-ekf"]["seconds"]) == 1
    assert (tmp_path / "scaling.png").is_file()
    assert "| paper-ekf |" in table.read_text()
    # the goals table: one row per speed target, each from the same round-robin runs
    contest = {r["method"] for r in res["batch_contest"]}
    assert {"paper-ekf", "mekf", "mekf-smoother"} <= contest
    goals = [g["goal"] for g in res["goals"]]
    assert "paper-ekf batch / vqf online batch" in goals
    assert all(isinstance(g["met"], bool) for g in res["goals"])
    assert "| goal | measured | target | met |" in table.read_text()
