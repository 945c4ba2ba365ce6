"""A detection written back as a ROS 2 bag (MCAP storage), so that Foxglove or rqt shows the alarms on
the recording's timeline: the input bag's topics (ROS 1 messages converted by `rosbags`) plus one
`diagnostic_msgs/DiagnosticArray` per sample on `/fdi/diagnostics`, stamped at the sample's grid time.

Its one `DiagnosticStatus` (name "fdi", hardware_id the robot) says what the arrival of that sample
decided: ERROR while a fault is declared (message "<fault> declared"), WARN where the pattern is not
assessed (a non-finite sample, e.g. in a gap of the recording), OK otherwise (the first sample
decides nothing yet); key/values: sample, fault (the declared one or ""), and the RBFN output of
each fault ("score <fault>", NaN where there is none).
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import tempfile
from pathlib import Path

from fdi.detect.detector import Detection
from fdi.detect.rule import NOT_ASSESSED

DIAGNOSTICS = "/fdi/diagnostics"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
OK, WARN, ERROR = 0, 1, 2  # DiagnosticStatus levels


def statuses(detection: Detection) -> list[tuple[int, str, str]]:
    """(level, message, declared fault or "") per sample of one run's `detection`."""
    out = [(OK, "first sample: no pattern decided yet", "")]
    for code in detection.alarms.tolist():
        if code == NOT_ASSESSED:
            out.append((WARN, "not assessed: a non-finite sample", ""))
        elif code > 0:
            name = detection.alarm_names[code - 1]
            out.append((ERROR, f"{name} declared", name))
        else:
            out.append((OK, "no fault", ""))
    return out


def write_diagnostics_bag(out: str | os.PathLike, source: str | os.PathLike, detection: Detection,
                          start_ns: int, dt: float, hardware_id: str, *, overwrite: bool = False) -> Path:
    """Write the rosbag2 directory `out`: the topics of the bag `source` and the diagnostics of one
    run's `detection`, whose sample k is at `start_ns` + k·dt. Written into a temporary directory
    beside `out` and renamed into place: a failure leaves no partial bag (an existing `out` is
    replaced only with `overwrite`)."""
    from rosbags.convert.converter import create_connections_converters
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    out = Path(out)
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out} exists; choose another path or pass --overwrite")
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    scores = [None, *detection.scores.tolist()]  # per sample: sample 0 decides no pattern
    dt_ns = round(dt * 1e9)  # the grid of fdi.datasets.bag.resample
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        writer = Writer(staging / out.name, version=9, storage_plugin=StoragePlugin.MCAP)
        with AnyReader([Path(source)], default_typestore=typestore) as reader, writer:
            with contextlib.redirect_stdout(io.StringIO()):  # rosbags prints the types it copies or migrates
                connections, converters = create_connections_converters(reader.connections, typestore, reader, writer)
            for connection, t, raw in reader.messages():
                writer.write(connections[(connection.id, connection.owner)], t,
                             converters[connection.msgtype](raw))
            diagnostics = writer.add_connection(DIAGNOSTICS, DIAGNOSTIC_ARRAY, typestore=typestore)
            for k, status in enumerate(statuses(detection)):
                t = start_ns + k * dt_ns
                array = _array(typestore.types, t, k, status, scores[k], detection.faults, hardware_id)
                writer.write(diagnostics, t, typestore.serialize_cdr(array, DIAGNOSTIC_ARRAY))
        if out.is_dir():
            shutil.rmtree(out)
        elif out.exists():
            out.unlink()
        os.replace(staging / out.name, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out


def _array(T: dict, t: int, sample: int, status: tuple[int, str, str], scores: list[float] | None,
           faults: tuple[str, ...], hardware_id: str) -> object:
    """The DiagnosticArray of one sample, stamped `t` (ns), from the message classes `T`."""
    level, message, fault = status
    values = [("sample", str(sample)), ("fault", fault)] + [
        (f"score {name}", f"{float('nan') if scores is None else scores[i]:.6g}") for i, name in enumerate(faults)]
    entry = T["diagnostic_msgs/msg/DiagnosticStatus"](
        level=level, name="fdi", message=message, hardware_id=hardware_id,
        values=[T["diagnostic_msgs/msg/KeyValue"](key=key, value=value) for key, value in values])
    stamp = T["builtin_interfaces/msg/Time"](sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
    return T[DIAGNOSTIC_ARRAY](header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=""), status=[entry])
