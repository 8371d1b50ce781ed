"""``scripts/gpu_run.py``, the GPU run of Ant, at tiny size on the CPU: it trains the
``gpu`` preset under a time budget, writes the coverage curve with the random row and
films the skills."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow
def test_gpu_script_at_tiny_size(tmp_path):
    out = str(tmp_path / "ant")
    log = tmp_path / "log.txt"
    with open(log, "w") as fh:
        proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "gpu_run.py"),
                               "--tiny", "--minutes", "1e-6", "--out", out],
                              stdout=subprocess.PIPE, stderr=fh, text=True, timeout=900)
    assert proc.returncode == 0, log.read_text()[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["iterations"] == 1  # the budget ended it after one iteration
    curve = json.load(open(result["curve"]))
    assert [r["iteration"] for r in curve["rows"]] == [1]
    assert curve["rows"][0]["wall_time"] > 0
    assert curve["random_policy_coverage"] == result["random_coverage"] > 0
    assert os.path.exists(out + "/coverage_curve.png")
    assert os.path.getsize(result["video"]) > 1000
    config = json.load(open(out + "/config.json"))
    assert config["q_updates"] == 2 and config["buffer_size"] == 800  # the tiny sizes
