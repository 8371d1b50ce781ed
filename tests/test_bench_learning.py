"""``benchmarks/bench_learning.py`` at tiny size: every (variant, method) is trained with
the changes and method it names, pinned runs side by side, and the table reads each
run's own coverage curve (a benchmark that trained the wrong thing would pass
silently otherwise)."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow  # two tiny trainings and their coverage curves: about a minute
def test_each_variant_and_method_is_what_was_trained(tmp_path):
    out = str(tmp_path / "bench")
    proc = subprocess.run(
        [sys.executable, os.path.join(ROOT, "benchmarks", "bench_learning.py"), "--env",
         "amoeba", "--minutes", "0.02", "--variant", "base:", "--variant",
         "small:hidden_size=32,num_envs=8", "--methods", "oracle_direction", "--skills", "2",
         "--checkpoint-every", "1", "--cores", "0", "--out", out],
        capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stderr.count("on core 0") == 4  # both trainings, both curves: one at a time
    res = json.load(open(os.path.join(out, "learning.json")))["results"]
    assert [(r["variant"], r["method"]) for r in res] == [("base", "oracle_direction"),
                                                           ("small", "oracle_direction")]
    for r in res:
        cfg = json.load(open(os.path.join(r["run"], "config.json")))
        assert cfg["method"] == "oracle_direction" and cfg["skills"] == 2
        assert (cfg["hidden_size"], cfg["num_envs"]) == (
            (32, 8) if r["variant"] == "small" else (128, 32))
        curve = json.load(open(os.path.join(r["run"], "coverage_curve.json")))
        assert r["rows"] == curve["rows"] and r["rows"], r["run"]
        assert r["random"] == curve["random_policy_coverage"] > 0
        # only the last checkpoint is kept once the curve is written (disk), and it is
        # the newest one the curve evaluated
        kept = os.listdir(os.path.join(r["run"], "checkpoints"))
        assert kept == [f"ckpt_{r['rows'][-1]['iteration']:08d}.msgpack"], kept
        assert len(r["rows"]) > 1
    table = open(os.path.join(out, "learning.md")).read()
    assert "| base | oracle_direction | 0 |" in table and "| small |" in table
