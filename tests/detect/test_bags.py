"""`fdi detect` on ROS bags written with `rosbags`: the report of the same data as `.npz`, the
diagnostics bag (one status per sample), and one line with exit 2 and nothing written for a bag
that cannot serve."""

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from fdi.cli import detect as detect_cli
from fdi.detect.detector import Detector
from fdi.detect.diagnostics import DIAGNOSTICS, ERROR, OK, WARN
from fdi.datasets.recording import read_recording
from fdi.testing.bags import LABEL_TOPIC, STORAGES, joint_states, labels, write_bag
from fdi.testing.synthetic import synthetic_recording

JOINTS = ["j1", "j2", "j3"]
BAG_ORDER = ["j3", "gripper", "j1", "j2"]  # another order and a joint the detector does not have
T0, DT_NS, SAMPLES, ONSET = 1_700_000_000_000_000_000, 10_000_000, 50, 20


@pytest.fixture(scope="module")
def named(detector):
    """The session's synthetic detector, with joint names (a bag's joints are matched by name)."""
    return Detector(detector.residual, detector.rbfn, detector.feature_scale, replace(detector.spec, joint_names=JOINTS))


@pytest.fixture(scope="module")
def data(named):
    """One run of fault 2 from interval ONSET: q, qd, tau (T, 3) numpy, labels (T−1,)."""
    rec = synthetic_recording(named, [2], SAMPLES, onset=ONSET, seed=5)
    return {k: rec[k][0].numpy() for k in ("q", "qd", "tau", "labels")}


def bag_messages(storage, data, stamps):
    """JointStates in BAG_ORDER (the extra joint's values are noise) and the labels as messages."""
    keep = np.isin(np.arange(len(data["q"])), list(stamps))
    extra = np.random.default_rng(1).normal(size=(int(keep.sum()), 1))
    columns = lambda x: np.concatenate([x[:, 2:3], extra, x[:, 0:2]], 1)  # noqa: E731
    return (joint_states(storage, list(stamps.values()), BAG_ORDER, *(columns(data[k][keep]) for k in ("q", "qd", "tau")))
            + labels(storage, [T0, T0 + ONSET * DT_NS], [0, 2]))


def bag_path(tmp_path, storage, name="run"):
    return tmp_path / (f"{name}.bag" if storage == "ros1" else name)


def detect(*args):
    return detect_cli.main([str(a) for a in args])


def test_a_bag_gives_the_report_of_the_same_data_as_npz(named, data, tmp_path, capsys):
    detector = named.save(tmp_path / "detector.pt")
    np.savez(tmp_path / "run.npz", q=data["q"], qd=data["qd"], tau=data["tau"], labels=data["labels"],
             joint_names=np.array(JOINTS))
    stamps = {k: T0 + k * DT_NS for k in range(SAMPLES)}
    bag = write_bag(tmp_path / "run_bag", "mcap", bag_messages("mcap", data, stamps))
    assert detect(detector, tmp_path / "run.npz", "--out", tmp_path / "npz") == 0
    from_npz = capsys.readouterr().out
    assert detect(detector, bag, "--labels", LABEL_TOPIC, "--out", tmp_path / "bag") == 0
    from_bag = capsys.readouterr().out
    a, b = (json.loads((tmp_path / d / "report.json").read_text()) for d in ("npz", "bag"))
    assert a["runs"] == b["runs"] and a["metrics"] == b["metrics"] and a["detector"] == b["detector"]
    assert a["runs"][0]["fault"] == "fault2" and a["metrics"]["missed"] == 0 and a["metrics"]["false_alarms"] == 0
    assert (b["recording"]["format"], b["recording"]["start_ns"]) == ("rosbag2", T0)
    assert from_npz.splitlines()[:-1] == from_bag.splitlines()[:-1]


@pytest.mark.parametrize("storage", STORAGES)
def test_the_diagnostics_bag_holds_one_status_per_sample(named, data, tmp_path, storage):
    from rosbags.highlevel import AnyReader
    rng = np.random.default_rng(2)
    dropped = 35
    stamps = {k: T0 + k * DT_NS + (int(rng.integers(-DT_NS // 10, DT_NS // 10)) if k else 0)
              for k in range(SAMPLES) if k != dropped}
    source = write_bag(bag_path(tmp_path, storage), storage, bag_messages(storage, data, stamps))
    out = tmp_path / "diagnostics"
    assert detect(named.save(tmp_path / "detector.pt"), source, "--labels", LABEL_TOPIC, "--out", tmp_path / "o",
                  "--bag-out", out) == 0
    report = json.loads((tmp_path / "o" / "report.json").read_text())["runs"][0]
    recording = read_recording(source, dt=named.dt, joint_names=JOINTS)
    detection = named.detect(recording.runs[0].q, recording.runs[0].qd, recording.runs[0].tau)
    assert report["not_assessed_patterns"] > 0 and report["fault"] == "fault2"
    with AnyReader([out]) as reader:
        assert {c.topic for c in reader.connections} == {"/joint_states", LABEL_TOPIC, DIAGNOSTICS}
        counts = {}
        statuses = []
        for connection, t, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            if connection.topic == DIAGNOSTICS:
                [status] = reader.deserialize(raw, connection.msgtype).status
                statuses.append((t, status))
    assert counts == {"/joint_states": SAMPLES - 1, LABEL_TOPIC: 2, DIAGNOSTICS: report["samples"]}
    assert [t for t, _ in statuses] == [T0 + k * DT_NS for k in range(report["samples"])]
    alarms = detection.alarms.tolist()
    assert [s.level for _, s in statuses] == [OK] + [ERROR if a > 0 else WARN if a < 0 else OK for a in alarms]
    first = report["first_alarm"]
    assert statuses[first][1].message == "fault2 declared" and all(s.level != ERROR for _, s in statuses[:first])
    values = {kv.key: kv.value for kv in statuses[first][1].values}
    assert values["sample"] == str(first) and values["fault"] == "fault2"
    assert [float(values[f"score {f}"]) for f in named.faults] == pytest.approx(
        detection.scores[first - 1].tolist(), rel=1e-5)
    assert statuses[first][1].hardware_id == named.robot


def test_bags_that_cannot_serve_exit_2_with_one_line_and_nothing_written(named, data, tmp_path, capsys):
    detector = named.save(tmp_path / "detector.pt")
    stamps = {k: T0 + k * DT_NS for k in range(SAMPLES)}
    write_bag(tmp_path / "good", "mcap", bag_messages("mcap", data, stamps))
    write_bag(tmp_path / "empty", "mcap", [])
    write_bag(tmp_path / "ints", "mcap", labels("mcap", [T0, T0 + DT_NS], [0, 1], topic="/joint_states"))
    write_bag(tmp_path / "slow", "mcap", bag_messages("mcap", data, {k: T0 + 2 * k * DT_NS for k in range(SAMPLES)}))
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(300))
    np.savez(tmp_path / "run.npz", q=data["q"], qd=data["qd"], tau=data["tau"])
    unnamed = Detector(named.residual, named.rbfn, named.feature_scale,
                       replace(named.spec, joint_names=None)).save(tmp_path / "unnamed.pt")
    cases = [((detector, tmp_path / "empty"), "empty: no topic /joint_states; the bag's topics are []"),
             ((detector, tmp_path / "good", "--topic", "/arm/joint_states"), "no topic /arm/joint_states"),
             ((detector, tmp_path / "ints"), "holds std_msgs/msg/Int32, expected sensor_msgs/msg/JointState"),
             ((detector, tmp_path / "junk.mcap"), "junk.mcap: cannot read as a ROS bag"),
             ((detector, tmp_path / "slow"), "sample period 0.02 s does not match the detector's 0.01 s"),
             ((detector, tmp_path / "run.npz"), "--bag-out: "),
             ((unnamed, tmp_path / "good"), "the detector's joint names and dt are needed")]
    for args, message in cases:
        assert detect(*args, "--out", tmp_path / "o", "--bag-out", tmp_path / "diagnostics") == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists() and not (tmp_path / "diagnostics").exists()
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no staging left


def test_an_existing_diagnostics_bag_is_replaced_only_with_overwrite(named, data, tmp_path, capsys):
    detector = named.save(tmp_path / "detector.pt")
    source = write_bag(tmp_path / "run", "sqlite3",
                       bag_messages("sqlite3", data, {k: T0 + k * DT_NS for k in range(SAMPLES)}))
    out = tmp_path / "diagnostics"
    assert detect(detector, source, "--out", tmp_path / "o", "--bag-out", out) == 0
    before = sorted((p.name, p.stat().st_size) for p in out.iterdir())
    assert detect(detector, source, "--out", tmp_path / "p", "--bag-out", out) == 2
    assert "diagnostics already exist" in capsys.readouterr().err and not (tmp_path / "p").exists()
    assert detect(detector, source, "--out", tmp_path / "o", "--bag-out", out, "--overwrite") == 0
    assert sorted((p.name, p.stat().st_size) for p in out.iterdir()) == before
    assert torch.equal(read_recording(out, dt=named.dt, joint_names=JOINTS).runs[0].q,
                       read_recording(source, dt=named.dt, joint_names=JOINTS).runs[0].q)
