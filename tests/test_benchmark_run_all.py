"""``python benchmarks/run_all.py --gpu`` (issue 21 item 4): refused in one line where JAX sees
no GPU (this CPU machine), and on a GPU each script's results named by the card."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("run_all", ROOT / "benchmarks" / "run_all.py")
run_all = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(run_all)


def test_gpu_run_is_refused_without_a_gpu():
    p = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "run_all.py"), "--gpu"],
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "no GPU" in p.stderr
    assert not list((ROOT / "benchmarks" / "results").glob("gpu_*.md"))


def test_the_card_names_the_results(tmp_path):
    assert run_all.gpu_card({"platform": "cpu", "kind": "cpu"}) is None
    card = run_all.gpu_card({"platform": "gpu", "kind": "NVIDIA H100 80GB HBM3"})
    assert card == "NVIDIA H100 80GB HBM3"
    assert run_all.card_slug(card) == "nvidia-h100-80gb-hbm3"
    cmds = run_all.gpu_commands(card, tmp_path)
    assert [c[0] for c in cmds] == [s for s, _ in run_all.GPU_SCRIPTS]
    for name, cmd, path in cmds:
        assert path == tmp_path / f"{name}_nvidia-h100-80gb-hbm3.json"
        assert cmd[1] == str(ROOT / "benchmarks" / f"{name}.py") and cmd[-2:] == [
            "--out",
            str(path),
        ]
        assert (ROOT / "benchmarks" / f"{name}.py").is_file()
