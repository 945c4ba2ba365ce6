"""The `fdi` command: its help, the subcommands' help, and the Hydra app found from any directory."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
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
    assert "  rbf=fs|grr|lrr|som\n" in helped.stdout and "  +robot=puma560|twolink|urdf\n" in helped.stdout
    assert "_base" not in helped.stdout and "_robust" not in helped.stdout  # shared configs are not choices
    wrong = fdi("train", "+robot=twolink", "rbf=kmeans", cwd=tmp_path)
    assert wrong.returncode == 2 and wrong.stderr == "fdi train: rbf=kmeans: no such option; choose from fs, grr, lrr, som\n"


def test_export_writes_a_program_and_refuses_to_overwrite(tmp_path, capsys):
    import json
    import onnx
    from fdi.testing.synthetic import synthetic_detector
    detector = synthetic_detector(seed=0)
    path = detector.save(tmp_path / "detector.pt")
    out = tmp_path / "monitor.onnx"
    assert main(["export", str(path), str(out)]) == 0
    meta = {p.key: json.loads(p.value) for p in onnx.load(out).metadata_props}
    assert meta["fdi.dof"] == detector.dof and meta["fdi.faults"] == detector.faults
    before = out.read_bytes()
    assert main(["export", str(path), str(out)]) == 2
    assert "monitor.onnx exists" in capsys.readouterr().err and out.read_bytes() == before
    assert main(["export", str(tmp_path / "none.pt"), str(tmp_path / "m2.onnx")]) == 2
    assert "detector file not found" in capsys.readouterr().err and not (tmp_path / "m2.onnx").exists()


def test_identify_reads_a_bag_and_refuses_to_overwrite(tmp_path, capsys):
    import json
    import warnings
    from fdi import robots, sim
    from fdi.testing.bags import joint_states, write_bag
    arm = robots.load("twolink")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the quintic saturates the torque: irrelevant to the fit's input
        runs = sim.simulate(arm, sim.Quintic(start=arm.poses["start"][None], goal=arm.poses["end"][None],
                                             duration=0.3), samples=30, dt=0.01)
    stamps = 1_700_000_000_000_000_000 + np.arange(31) * 10_000_000
    tau = runs.tau[0].tolist() + [runs.tau[0, -1].tolist()]  # a sample's effort; the last repeats
    bag = write_bag(tmp_path / "free", "mcap", joint_states("mcap", stamps, arm.joint_names, runs.q[0].numpy(),
                                                            runs.qd[0].numpy(), tau))
    out = tmp_path / "identified.json"
    args = ["identify", str(bag), "--robot", "twolink", "--dt", "0.01", "--iterations", "2", "--out", str(out)]
    assert main(args) == 0
    assert "30 fault-free intervals" in capsys.readouterr().out
    assert json.loads(out.read_text())["recording"] == str(bag)
    assert main(args) == 2 and capsys.readouterr().err == f"fdi identify: error: {out} exists; use --overwrite or another --out\n"


def test_a_misspelt_key_exits_2_with_one_line_naming_the_closest_key(tmp_path):
    done = fdi("train", "+robot=twolink", "rbf.radus_scale=2", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "fdi train: rbf.radus_scale: no such key; did you mean rbf.radius_scale? (+rbf.radus_scale=... adds a new one)"]
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("override, line", [
    ("robot.n_consecutive=2",  # a setting of another group: found by its name
     "fdi train: robot.n_consecutive: no such key; did you mean detector.n_consecutive? "
     "(+robot.n_consecutive=... adds a new one)"),
    ("rbf.radii=[0.1,0.1]",  # one value for a group of settings: Hydra's message is a merge error
     "fdi train: rbf.radii: a group of settings (none, std), not one value; set one of them, e.g. "
     "rbf.radii.none=[0.1,0.1]"),
])
def test_a_key_of_another_group_or_a_group_given_one_value_exits_2_with_one_line(override, line, tmp_path):
    done = fdi("train", "+robot=twolink", override, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [line]
    assert not (tmp_path / "run").exists()


def test_a_key_with_a_mandatory_value_is_no_misspelling():
    from fdi.cli.train import check_keys
    check_keys(["+robot=urdf", "robot.urdf=/arm.urdf"])  # robot.urdf is `???` there: no exit
    with pytest.raises(SystemExit):
        check_keys(["+robot=urdf", "robot.urfd=/arm.urdf"])
