"""Data splits read from recordings (`robot.data.<split>.recording`): the same data as the runs
written, and one clear message for each input that does not fit the robot config."""

import json

import numpy as np
import pytest
import torch

from fdi import datasets, robots, sim
from fdi.errors import ConfigError
from fdi.datasets.splits import IDENTIFIED_FILE, identify_nominal, nominal_robot, plain
from tests.datasets.test_splits import compose

SMALL = ["robot.data.mlp.trajectories=3", "robot.data.mlp.window=30", "robot.data.rbf_train.trajectories=1",
         "robot.data.rbf_train.samples=8", "robot.data.rbf_train.window=60"]


@pytest.fixture(scope="module")
def config():
    return plain(compose("twolink", *SMALL))


@pytest.fixture(scope="module")
def simulated(config):
    return datasets.make_split(config, "mlp"), datasets.make_split(config, "rbf_train")


def write_npz(path, runs, **changes):
    arrays = {"q": runs.q.numpy(), "qd": runs.qd.numpy(), "tau": runs.tau.numpy(), "labels": runs.labels.numpy(),
              "joint_names": np.array(runs.joint_names), "dt": np.array(runs.dt)}
    arrays.update(changes)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


def write_csv(path, runs):
    B, T1, n = runs.q.shape
    header = ["run", "t", *[f"{k}_{name}" for k in ("q", "qd", "tau") for name in runs.joint_names], "label"]
    tau = torch.cat([runs.tau, torch.full((B, 1, n), float("nan"))], 1)  # no torque after the last sample
    label = torch.cat([runs.labels, torch.zeros(B, 1, dtype=torch.int64)], 1)
    rows = [[b, t * runs.dt, *runs.q[b, t].tolist(), *runs.qd[b, t].tolist(), *tau[b, t].tolist(), int(label[b, t])]
            for b in range(B) for t in range(T1)]
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(repr(float(v)) if not isinstance(v, int) else str(v)
                                                                 for v in row) for row in rows) + "\n")
    return path


def recorded(config, split, path, **changes):
    cfg = {**config, "data": {**config["data"], split: {**config["data"][split], "recording": str(path), **changes}}}
    return datasets.make_split(cfg, split)


@pytest.mark.parametrize("suffix", ["npz", "csv", "pt"])
def test_a_recording_gives_the_runs_written(config, simulated, tmp_path, suffix):
    for split, runs in zip(("mlp", "rbf_train"), simulated):
        path = tmp_path / f"{split}.{suffix}"
        {"npz": write_npz, "csv": write_csv, "pt": lambda p, r: r.save(p)}[suffix](path, runs)
        got = recorded(config, split, path)
        for name in ("q", "qd", "tau", "labels"):
            assert torch.equal(getattr(got, name), getattr(runs, name)), (split, name)
        assert got.fault_names == runs.fault_names and got.dt == runs.dt
        assert got.fault_class.tolist() == runs.fault_class.tolist() and got.onset.tolist() == runs.onset.tolist()


def test_samples_cut_each_run_into_windows(config, simulated, tmp_path):
    runs = simulated[0]  # 3 runs of 10 intervals
    got = recorded(config, "mlp", write_npz(tmp_path / "r.npz", runs), samples=4)
    assert got.q.shape == (6, 5, 2)  # 2 windows per run, the last 2 intervals dropped
    assert torch.equal(got.q[1], runs.q[0, 4:9]) and torch.equal(got.tau[3], runs.tau[1, 4:8])
    # samples beyond the file's runs: the runs whole (a split written for simulation needs no edit)
    got = recorded(config, "mlp", write_npz(tmp_path / "r.npz", runs), samples=12)
    assert torch.equal(got.q, runs.q) and torch.equal(got.tau, runs.tau)


def test_bad_recordings_are_refused_one_message_each(config, simulated, tmp_path):
    mlp, faulty = simulated
    cases = [
        ("mlp", write_npz(tmp_path / "dof.npz", mlp, q=np.zeros((3, 11, 3)), qd=np.zeros((3, 11, 3)),
                          tau=np.zeros((3, 10, 3)), joint_names=None), {},
         r"dof.npz \(run 0\): 3 joints, but robot 'twolink' has 2"),
        ("mlp", write_npz(tmp_path / "order.npz", mlp, joint_names=np.array(["elbow", "shoulder"])), {},
         r"joint order differs from robot 'twolink''s: recording \['elbow', 'shoulder'\].*in the order \[1, 0\]"),
        ("mlp", write_npz(tmp_path / "names.npz", mlp, joint_names=np.array(["a", "b"])), {},
         r"joint names differ from robot 'twolink''s.*not in robot 'twolink': \['a', 'b'\]"),
        ("mlp", write_npz(tmp_path / "dt.npz", mlp, dt=np.array(0.02)), {},
         r"dt.npz: dt: sample period 0.02 s does not match robot 'twolink''s 0.01 s"),
        ("mlp", write_npz(tmp_path / "times.npz", mlp, t=np.arange(11) * 0.005), {},
         r"times.npz \(run 0\): t: the recording's sample period .* does not match robot 'twolink''s dt = 0.01 s"),
        ("mlp", write_npz(tmp_path / "one.npz", mlp, q=mlp.q[:, :1].numpy(), qd=mlp.qd[:, :1].numpy(),
                          tau=mlp.tau[:, :1].numpy(), labels=None), {},
         r"one.npz \(run 0\): 1 sample\(s\); a run needs at least 2"),
        ("mlp", write_npz(tmp_path / "nan.npz", mlp, qd=np.where(np.arange(11)[None, :, None] == 4, np.nan,
                                                                 mlp.qd.numpy())), {},
         r"nan.npz \(run 0\): qd: non-finite value nan at index \(4, 0\)"),
        ("rbf_train", write_npz(tmp_path / "class.npz", faulty, labels=np.where(faulty.labels.numpy() == 1, 5,
                                                                                faulty.labels.numpy())), {},
         r"class.npz \(run 0\): label 5 at interval 0 is not a class of this data set"),
        ("mlp", write_npz(tmp_path / "faulty.npz", mlp, labels=np.ones((3, 10), dtype=np.int64)), {},
         r"faulty.npz \(run 0\): label 1 at interval 0 is not a class of this data set: \{0: 'none'\}"),
        ("rbf_train", write_npz(tmp_path / "two.npz", faulty, labels=np.tile([1, 1, 2, 2, 0, 0, 0, 0], (3, 1))), {},
         r"two.npz \(run 0, samples 0..8\): labels \[0, 1, 2\] change more than once"),
        ("mlp", tmp_path / "missing.npz", {}, r"recording not found: .*missing.npz"),
    ]
    for split, path, changes, message in cases:
        with pytest.raises(ConfigError, match=rf"data.{split}.recording: .*{message}"):
            recorded(config, split, path, **changes)


def test_the_mlp_needs_two_patterns(config, simulated, tmp_path):
    from fdi.datasets.patterns import mlp_patterns
    mlp = simulated[0]
    runs = recorded(config, "mlp", write_npz(tmp_path / "tiny.npz", mlp[:1]), samples=1)[:1]
    with pytest.raises(ValueError, match=r"recorded: 1 finite pattern\(s\) of 1; the MLP needs at least 2"):
        mlp_patterns(runs, [0, 1], name="recorded")


def write_joint_state_bag(path, runs, b, storage="mcap"):
    """Run `b` of `runs` as a bag: JointStates on /joint_states stamped every dt (the torque after the
    last sample repeats the last), and its labels on /fdi/label where they change."""
    from fdi.testing.bags import joint_states, labels, write_bag
    stamps = 1_700_000_000_000_000_000 + np.arange(runs.q.shape[1]) * round(runs.dt * 1e9)
    tau = torch.cat([runs.tau[b], runs.tau[b, -1:]])
    changes = [0] + [i for i in range(1, runs.labels.shape[1]) if runs.labels[b, i] != runs.labels[b, i - 1]]
    return write_bag(path, storage, joint_states(storage, stamps, runs.joint_names, runs.q[b].numpy(),
                                                 runs.qd[b].numpy(), tau.numpy())
                     + labels(storage, stamps[changes], runs.labels[b, changes].tolist()))


def test_a_bag_gives_the_run_written(config, simulated, tmp_path):
    from fdi.datasets.splits import data_identity
    faulty = simulated[1]
    b = int(faulty.fault_class.nonzero()[0, 0])  # a run with a fault: its labels come from the label topic
    bag = write_joint_state_bag(tmp_path / "faulty", faulty, b)
    got = recorded(config, "rbf_train", bag, labels="/fdi/label")
    for name in ("q", "qd", "tau", "labels"):
        assert torch.equal(getattr(got, name)[0], getattr(faulty, name)[b]), name
    assert got.fault_class.tolist() == [int(faulty.fault_class[b])] and got.onset.tolist() == [int(faulty.onset[b])]
    assert recorded(config, "rbf_train", bag).fault_class.tolist() == [0]  # without its label topic: fault-free
    with pytest.raises(ConfigError, match=r"data.mlp.recording: .*faulty /joint_states: sample period 0.01 s does "
                                          r"not match robot 'twolink''s 0.02 s"):
        recorded({**config, "dt": 0.02}, "mlp", bag)
    cfg = {**config, "data": {**config["data"], "rbf_train": {**config["data"]["rbf_train"], "recording": str(bag)}}}
    first = data_identity(cfg, "rbf_train")["sha256"]
    write_joint_state_bag(tmp_path / "other", faulty, b, storage="sqlite3")
    cfg["data"]["rbf_train"]["recording"] = str(tmp_path / "other")
    assert len(first) == 64 and data_identity(cfg, "rbf_train")["sha256"] != first


def write_noisy_torque_recording(path):
    """(path, runs, logged torque): 4 fault-free closed-loop runs of 30 intervals of the twolink
    config's own arm (the nominal model is exact) with torque dither [3, 0.6] N·m, whose logged
    torque carries noise of twice the dither, written unlabelled: shorter than scenario_val's
    samples, while its conditions name faults."""
    robot = robots.load("twolink")
    start, goal = sim.random_motions(robot, 4, torch.Generator().manual_seed(0), 0.2, 2.0, 0.8)
    dither = torch.tensor([3.0, 0.6], dtype=torch.float64)
    runs = sim.simulate(robot, sim.Quintic(start, goal, 1.0), 30, 0.01, substeps=4, seed=1, dither=dither.tolist(),
                        controller=sim.ComputedTorque(robot, 100.0, 20.0))
    logged = runs.tau + 2 * dither * torch.randn(runs.tau.shape, generator=torch.Generator().manual_seed(2),
                                                 dtype=torch.float64)
    return write_npz(path, runs, tau=logged.numpy(), labels=None), runs, logged


@pytest.fixture(scope="module")
def noisy_torque_recording(tmp_path_factory):
    return write_noisy_torque_recording(tmp_path_factory.mktemp("noisy") / "noisy_torque.npz")


def test_a_split_written_for_simulation_takes_a_recording_as_it_is(noisy_torque_recording, caplog):
    path, runs, logged = noisy_torque_recording
    cfg = plain(compose("twolink", f"robot.data.scenario_val.recording={path}"))  # no `+`
    assert cfg["data"]["scenario_val"]["samples"] == 300 and "locked_joint0" in cfg["data"]["scenario_val"]["conditions"]
    with caplog.at_level("WARNING", logger="fdi.datasets.splits"):
        got = datasets.make_split(cfg, "scenario_val")
    assert got.q.shape == (4, 31, 2) and torch.equal(got.q, runs.q) and torch.equal(got.tau, logged)
    assert int(got.labels.abs().sum()) == 0 and got.faults == (None,) * 4
    assert [r.message for r in caplog.records if r.name == "fdi.datasets.splits"] == [
        f"data.scenario_val.recording: {path} has no labels: its runs are read as fault-free (the split's "
        "conditions name faults; label the recording for a split that needs them)"]
    assert cfg["data"]["fig8"]["recording"] is None and datasets.make_split(cfg, "fig8").q.shape == (1, 201, 2)  # simulated


def test_an_identification_that_predicts_the_torque_worse_is_refused(noisy_torque_recording, tmp_path, caplog):
    # the user's case: on a noisy torque channel the fit lowers the one-step velocity error and
    # raises the torque error; the held-out check refuses it and the URDF's model is kept
    path, _, _ = noisy_torque_recording
    cfg = plain(compose("twolink", f"robot.data.scenario_val.recording={path}", "robot.nominal.identify=true",
                        "robot.nominal.split=scenario_val", "robot.nominal.iterations=10"))
    with caplog.at_level("WARNING", logger="fdi.datasets.identification"):
        result = identify_nominal(cfg, tmp_path, seed=0)
    before, after = result["heldout_before"], result["heldout_after"]
    assert result["held_out"] == "1 of 4 runs held out" and result["accepted"] is False
    assert all(a < b for a, b in zip(after["velocity_rms"], before["velocity_rms"]))  # velocity alone: better
    worst = max(range(2), key=lambda j: after["torque_rms"][j] / before["torque_rms"][j])
    assert after["torque_rms"][worst] > 1.5 * before["torque_rms"][worst]
    joint = ("shoulder", "elbow")[worst]
    assert result["reason"].startswith(
        f"joint '{joint}': held-out torque rms error {after['torque_rms'][worst]:.4g} N·m with the identified model "
        f"against {before['torque_rms'][worst]:.4g} N·m with the nominal one")
    assert [r.message for r in caplog.records if r.name == "fdi.datasets.identification"] == [
        f"identification refused, the nominal model is kept: {result['reason']}"]
    saved = json.loads((tmp_path / IDENTIFIED_FILE).read_text())
    assert {k: saved[k] for k in result} == result and saved["split"] == "scenario_val"
    model, urdf = nominal_robot(cfg, tmp_path), robots.load("twolink")
    for name, value in urdf.parameters.items():
        assert torch.equal(getattr(model, name), value), name
