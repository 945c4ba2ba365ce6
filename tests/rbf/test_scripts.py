"""The Example 1 and UCI scripts end to end (small, into tmp_path), the misses study's bad input,
and the figure writer."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from matplotlib.figure import Figure

from fdi.plots import receptive_field_figure, save_figures
from fdi.rbf import RBFN

ROOT = Path(__file__).resolve().parents[2]


def run(script: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "studies" / script), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)


@pytest.mark.slow  # the script in a fresh interpreter
def test_example1_prints_two_units_per_method_and_writes_four_figures(tmp_path):
    done = run("example1.py", "--out", str(tmp_path / "ex1"))
    assert done.returncode == 0, done.stderr
    assert "FS: 2 units" in done.stdout and "SOM: 2 units" in done.stdout
    names = sorted(p.name for p in (tmp_path / "ex1").iterdir())
    assert names == ["fig4_fs_train.png", "fig5_som_train.png", "fig6_fs_test.png", "fig7_som_test.png"]
    assert all((tmp_path / "ex1" / n).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for n in names)


@pytest.mark.slow  # the script in a fresh interpreter
def test_uci_script_names_the_missing_data(tmp_path):
    done = run("uci_failures.py", "--data", str(tmp_path))
    assert done.returncode == 1
    assert f"{tmp_path} lacks lp1.data, lp2.data" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.slow  # the script in a fresh interpreter
def test_misses_names_a_directory_that_is_not_a_run(tmp_path):
    done = run("misses.py", str(tmp_path))
    assert done.returncode == 1
    assert f"{tmp_path}: no config.json; expected the directory of a finished training run" in done.stderr
    assert "Traceback" not in done.stderr and "| run dir |" not in done.stdout


def test_a_failing_figure_leaves_no_file(tmp_path):
    class Broken(Figure):
        def savefig(self, *args, **kwargs):
            raise RuntimeError("render failed")

    net = RBFN(torch.ones(2), 1, centers=torch.zeros(1, 2), weights=torch.ones(1, 1))
    good = receptive_field_figure(net, torch.randn(10, 2), torch.zeros(10, dtype=torch.int64), "ok")
    with pytest.raises(RuntimeError, match="render failed"):
        save_figures({"good": good, "broken": Broken()}, tmp_path / "figs")
    assert not (tmp_path / "figs").exists() or not any((tmp_path / "figs").iterdir())
