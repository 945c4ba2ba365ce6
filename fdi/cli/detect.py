"""`fdi detect`: run a saved detector on a recording; print the alarms, write a JSON report and a PNG figure.

    fdi detect DETECTOR.pt RECORDING [--out DIR] [--plot-run NAME]
    fdi detect DETECTOR.pt run_bag/ [--topic /joint_states] [--labels TOPIC] [--bag-out PATH]

Recording layouts (details in `fdi/datasets/recording.py` and docs/detector.md):
- .npz: arrays q, qd (T, dof) or (B, T, dof); tau with T or T−1 rows (held over the following
  interval); optional t (T,) or (B, T) seconds, labels (T−1,) or (B, T−1) ints, joint_names
  (dof,) strings, dt (s).
- .csv: a header, one row per sample: q_<j>, qd_<j>, tau_<j> for each joint (j = 1..dof, or the
  joint names), optional t, label, run (contiguous rows per run; runs may differ in length).
- an fdi.sim.Runs file (.npz or .pt, `Runs.save`): its runs, labels, dt, joint and fault names.
- a ROS bag (rosbag2 directory, .db3 or .mcap; ROS 1 .bag): sensor_msgs/JointState on --topic, one
  run, joints matched by name to the detector's, resampled onto its dt (rules in fdi/datasets/bag.py;
  gaps give not-assessed samples); --labels: a topic of std_msgs integers.
labels: the fault class acting over the interval from that sample to the next (0 = none, k = the
detector's fault k); the last sample's label is ignored.

Outputs, in --out (default outputs/detect/<recording name>/ in the working directory), each written
atomically and never overwritten without --overwrite: report.json (detector, recording, per run: first alarm, fault,
declarations, not-assessed samples; with labels the metrics of fdi.evaluate.metrics.run_metrics,
not-assessed patterns counting as the previous decision) and scores.png (one run's RBFN outputs
and alarms). --bag-out PATH (a bag input only): a rosbag2 (MCAP) of the input's topics and one
diagnostic_msgs/DiagnosticArray per sample on /fdi/diagnostics (fdi/detect/diagnostics.py). Samples are numbered from 0; a declaration's start is the sample whose arrival
raised it. Exit status 2 with one line on bad input (the detector, the recording, a sample period
or joint order that does not match), and nothing written.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import torch

from fdi.detect.detector import DT_RTOL, Detection, Detector
from fdi.detect.diagnostics import write_diagnostics_bag
from fdi.evaluate.metrics import run_metrics
from fdi.datasets.recording import Recording, read_recording
from fdi.files import write_atomic
from fdi.plots import detection_figure, save_figures

REPORT, FIGURE = "report.json", "scores"


def declarations(alarms: torch.Tensor, faults: list[str]) -> list[dict]:
    """Maximal spans of one declared fault in one run's alarms `(T−1,)`, as sample indices
    (pattern i is decided at sample i + 1), `end` inclusive."""
    spans, codes = [], alarms.tolist()
    for i, code in enumerate(codes):
        if code > 0 and (i == 0 or codes[i - 1] != code):
            spans.append({"fault": faults[code - 1], "start": i + 1, "end": i + 1})
        elif code > 0:
            spans[-1]["end"] = i + 1
    return spans


def run_report(name: str, detection: Detection, t: torch.Tensor | None, dt: float) -> dict:
    time_of = (lambda s: float(t[s])) if t is not None else (lambda s: s * dt)  # noqa: E731
    first = detection.first_alarm
    return {
        "run": name, "samples": detection.nonfinite.shape[-1],
        "first_alarm": first, "first_alarm_time": time_of(first) if first >= 0 else None,
        "fault": detection.fault,
        "declarations": [dict(d, start_time=time_of(d["start"]), end_time=time_of(d["end"]))
                         for d in declarations(detection.alarms, list(detection.alarm_names))],
        "not_assessed_patterns": int(detection.not_assessed.sum()),
        "nonfinite_samples": detection.nonfinite.nonzero().flatten().tolist(),
    }


def pad(rows: list[torch.Tensor]) -> torch.Tensor:
    """Stack runs of different lengths, padding with 0 (no alarm / no fault: neutral for the metrics)."""
    out = torch.zeros(len(rows), max(len(r) for r in rows), dtype=torch.long)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


def analyse(detector: Detector, recording: Recording, dt_rtol: float) -> tuple[dict, list[Detection]]:
    detections = [detector.detect(run.q, run.qd, run.tau, t=run.t, dt=recording.dt,
                                  joint_names=recording.joint_names, dt_rtol=dt_rtol)
                  for run in recording.runs]
    labelled = [run.labels is not None for run in recording.runs]
    metrics = None
    if all(labelled):
        n = len(detector.faults)
        if recording.fault_names is not None and recording.fault_names != detector.faults:
            raise ValueError(f"{recording.source}: its label classes 1.. are {recording.fault_names}, the "
                             f"detector's faults are {detector.faults}: the labels would mean other faults")
        for run in recording.runs:
            if run.labels.numel() and (run.labels.min() < 0 or run.labels.max() > n):
                raise ValueError(f"{recording.source} (run {run.name}): labels must lie in 0..{n} "
                                 f"(0 = none, k = {detector.faults}[k-1]); found "
                                 f"{int(run.labels.min())}..{int(run.labels.max())}")
        metrics = run_metrics(pad([d.held_alarms() for d in detections]),
                              pad([run.labels for run in recording.runs]), n, len(detector.alarm_names)).as_dict()
    elif any(labelled):
        raise ValueError(f"{recording.source}: only some runs have labels; give all or none")
    report = {
        "detector": {"robot": detector.robot, "dof": detector.dof, "joints": detector.joints,
                     "joint_names": detector.joint_names, "dt": detector.dt, "faults": detector.faults,
                     "n_consecutive": detector.n_consecutive, "threshold": detector.threshold,
                     "unknown_threshold": detector.unknown_threshold, "residual_gate": detector.residual_gate,
                     "unknown_consecutive": detector.unknown_consecutive, "alarm_names": detector.alarm_names},
        "recording": {"path": recording.source, "format": recording.format, "runs": len(recording.runs),
                      "joint_names": recording.joint_names, "start_ns": recording.start_ns},
        "runs": [run_report(run.name, d, run.t, detector.dt) for run, d in zip(recording.runs, detections)],
        "metrics": metrics,
    }
    return report, detections


def summary(report: dict) -> str:
    lines = []
    for run in report["runs"]:
        head = f"run {run['run']} ({run['samples']} samples): "
        if run["fault"] is None:
            head += "no fault declared"
        else:
            head += (f"{run['fault']} declared at sample {run['first_alarm']} "
                     f"(t = {run['first_alarm_time']:.6g} s)")
        spans = ", ".join(f"{d['fault']} {d['start']}-{d['end']}" for d in run["declarations"])
        lines.append(head + (f"; declarations (samples): {spans}" if spans else ""))
        if run["not_assessed_patterns"]:
            lines.append(f"  {run['not_assessed_patterns']} pattern(s) not assessed: non-finite samples "
                         f"{run['nonfinite_samples'][:10]}{' ...' if len(run['nonfinite_samples']) > 10 else ''}")
    m = report["metrics"]
    if m is not None:
        delay = "n/a" if m["mean_delay_samples"] is None else f"{m['mean_delay_samples']:.3g}"
        lines.append(f"metrics over {m['test_runs']} run(s): false alarms {m['false_alarms']}, missed "
                     f"{m['missed']}, mis-isolated {m['misisolated']}, mean delay {delay} samples")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fdi detect", description=__doc__.split("\n\n")[0])
    parser.add_argument("detector", type=Path, help="detector.pt written by the training pipeline")
    parser.add_argument("recording", type=Path, help=".npz, .csv, fdi.sim.Runs file or ROS bag")
    parser.add_argument("--topic", help="a bag's sensor_msgs/JointState topic (default /joint_states)")
    parser.add_argument("--labels", metavar="TOPIC", help="a bag's topic of fault labels (std_msgs integers)")
    parser.add_argument("--bag-out", type=Path, metavar="PATH",
                        help="write the input bag's topics and the diagnostics per sample as a rosbag2 (MCAP)")
    parser.add_argument("--out", type=Path, help="output directory (default outputs/detect/<recording>)")
    parser.add_argument("--plot-run", help="name of the run to plot (default: the first)")
    parser.add_argument("--dt-rtol", type=float, default=DT_RTOL,
                        help=f"relative tolerance of the sample period check (default {DT_RTOL:g})")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing report, figure and --bag-out")
    args = parser.parse_args(argv)
    out = args.out or Path("outputs", "detect", args.recording.stem)
    targets = [out / REPORT, out / f"{FIGURE}.png", *([args.bag_out] if args.bag_out else [])]
    try:
        existing = [str(p) for p in targets if p.exists()]
        if existing and not args.overwrite:
            raise ValueError(f"{', '.join(existing)} already exist(s); choose another --out or pass --overwrite")
        detector = Detector.load(args.detector)
        recording = read_recording(args.recording, dt=detector.dt, joint_names=detector.joint_names,
                                   topic=args.topic, labels=args.labels)
        if args.bag_out is not None and recording.start_ns is None:
            raise ValueError(f"--bag-out: {args.recording} is not a ROS bag; the diagnostics bag copies a bag's topics")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            report, detections = analyse(detector, recording, args.dt_rtol)
        report["detector"]["path"] = str(args.detector)
        report["warnings"] = sorted({str(w.message) for w in caught})
        names = [run.name for run in recording.runs]
        if args.plot_run is not None and args.plot_run not in names:
            raise ValueError(f"--plot-run {args.plot_run!r}: no such run; runs are {names[:20]}")
        plot = 0 if args.plot_run is None else names.index(args.plot_run)
    except (ValueError, FileNotFoundError) as err:
        print(f"fdi detect: error: {err}", file=sys.stderr)
        return 2
    for message in report["warnings"]:
        print(f"fdi detect: warning: {message}", file=sys.stderr)
    run = recording.runs[plot]
    figure = detection_figure(detections[plot].scores, detections[plot].alarms, detector.faults,
                              detector.threshold, dt=detector.dt, labels=run.labels,
                              title=f"{args.recording.name}, run {run.name}")
    report["figure"] = {"path": f"{FIGURE}.png", "run": run.name}
    text = json.dumps(report, indent=2) + "\n"
    if args.bag_out is not None:  # first: a bag that cannot be written leaves no report either
        try:
            write_diagnostics_bag(args.bag_out, args.recording, detections[0], recording.start_ns, detector.dt,
                                  detector.robot, overwrite=args.overwrite)
        except OSError as err:
            print(f"fdi detect: error: --bag-out {args.bag_out}: {err}", file=sys.stderr)
            return 2
    save_figures({FIGURE: figure}, out)
    write_atomic(out / REPORT, text.encode())
    print(summary(report))
    print(f"wrote {', '.join(str(p) for p in targets)}")
    return 0
