"""ROS bags written with `rosbags` for the tests: `sensor_msgs/JointState` samples (and integer
labels) in a rosbag2 (sqlite3 or MCAP storage, a directory) or a ROS 1 bag (a `.bag` file)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

STORAGES = ("sqlite3", "mcap", "ros1")
LABEL_TOPIC = "/fdi/label"


def _typestore(storage: str):
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE)


def write_bag(path: str | os.PathLike, storage: str, messages: Sequence[tuple[str, str, int, object]]) -> Path:
    """A bag of `messages`, each (topic, message type, log time ns, message of `bag_types(storage)`)."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin, Writer as Writer2
    path, typestore = Path(path), _typestore(storage)
    writer = Writer1(path) if storage == "ros1" else Writer2(
        path, version=9, storage_plugin=StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
    serialize = typestore.serialize_ros1 if storage == "ros1" else typestore.serialize_cdr
    connections = {}
    with writer:
        for topic, msgtype, t, message in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=typestore)
            writer.write(connections[topic], t, serialize(message, msgtype))
    return path


def bag_types(storage: str) -> dict:
    """The message classes of the storage's ROS distribution, by type name."""
    return _typestore(storage).types


def joint_states(storage: str, stamps_ns: Sequence[int], names: Sequence[str], q: np.ndarray, qd: np.ndarray,
                 tau: np.ndarray, topic: str = "/joint_states") -> list[tuple[str, str, int, object]]:
    """One JointState per stamp (values `(N, len(names))`), logged at its stamp."""
    T = bag_types(storage)
    seq = {"seq": 0} if storage == "ros1" else {}  # ROS 1 headers carry a sequence number
    out = []
    for i, t in enumerate(stamps_ns):
        stamp = T["builtin_interfaces/msg/Time"](sec=int(t) // 1_000_000_000, nanosec=int(t) % 1_000_000_000)
        message = T["sensor_msgs/msg/JointState"](header=T["std_msgs/msg/Header"](**seq, stamp=stamp, frame_id=""), name=list(names),
                                                  position=np.asarray(q[i], dtype=np.float64),
                                                  velocity=np.asarray(qd[i], dtype=np.float64),
                                                  effort=np.asarray(tau[i], dtype=np.float64))
        out.append((topic, "sensor_msgs/msg/JointState", int(t), message))
    return out


def labels(storage: str, times_ns: Sequence[int], values: Sequence[int],
           topic: str = LABEL_TOPIC) -> list[tuple[str, str, int, object]]:
    """std_msgs/Int32 label messages logged at `times_ns`."""
    T = bag_types(storage)
    return [(topic, "std_msgs/msg/Int32", int(t), T["std_msgs/msg/Int32"](data=int(v))) for t, v in zip(times_ns, values)]
