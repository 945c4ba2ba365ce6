"""The `fdi` command: its help, the subcommands' help, and the Hydra app found from any directory."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fdi.cli import COMMANDS, main

ROOT = Path(__file__).resolve().parents[1]


def fdi(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`python -m fdi ARGS` in `cwd`, with this clone first on the path."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "fdi", *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300)


def test_help_lists_every_command(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: fdi {train,detect,export,identify,summarize}")
    assert all(f"  {name:<10} {text}" in out for name, text in COMMANDS.items())
    assert main([]) == 2 and "usage: fdi" in capsys.readouterr().err


def test_an_unknown_command_is_one_line(capsys):
    assert main(["tarin"]) == 2
    assert capsys.readouterr().err == "fdi: unknown command 'tarin'; choose from " + ", ".join(COMMANDS) + "\n"


@pytest.mark.parametrize("name", ["detect", "export", "identify", "summarize"])
def test_each_command_says_what_it_does(name, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([name, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: fdi {name}") and f"`fdi {name}`:" in out


def test_train_composes_the_repository_configs_from_another_directory(tmp_path):
    done = fdi("train", "+robot=twolink", "rbf=fs", "--cfg", "job", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "method: fs" in done.stdout and "name: twolink" in done.stdout
    assert not (tmp_path / "outputs").exists()
    helped = fdi("train", "--help", cwd=tmp_path)
    assert helped.returncode == 0 and helped.stdout.startswith("fdi train: train and evaluate")
    wrong = fdi("train", "+robot=twolink", "rbf=kmeans", cwd=tmp_path)
    assert wrong.returncode == 2 and wrong.stderr == "fdi train: rbf=kmeans: no such option; choose from fs, grr, lrr, som\n"


def test_export_writes_a_program_and_refuses_to_overwrite(tmp_path, capsys):
    import torch
    from fdi.testing.synthetic import synthetic_detector
    detector = synthetic_detector(seed=0)
    path = detector.save(tmp_path / "detector.pt")
    assert main(["export", str(path), str(tmp_path / "monitor.pt")]) == 0
    program = torch.jit.load(tmp_path / "monitor.pt")
    assert program.dof == detector.dof and list(program.faults) == detector.faults
    before = (tmp_path / "monitor.pt").read_bytes()
    assert main(["export", str(path), str(tmp_path / "monitor.pt")]) == 2
    assert "monitor.pt exists" in capsys.readouterr().err and (tmp_path / "monitor.pt").read_bytes() == before
    assert main(["export", str(tmp_path / "none.pt"), str(tmp_path / "m2.pt")]) == 2
    assert "detector file not found" in capsys.readouterr().err and not (tmp_path / "m2.pt").exists()
