"""What the robust detectors miss, and why: each catalogue fault (with --outside: each fault outside
the catalogue) that changes the motion (by 3 × the velocity noise against its fault-free twin) and
that the detector never declares, on the run's `scenario_test`.

For each miss it prints where the fault began, the faulty joint's true speed there, and:
- kind: `held` when the faulty joint never moves after the onset (|q̇| below the 3 σ change
  throughout: a dead joint that friction holds, or a lock), so that what changed is that its twin
  moved; `moving` otherwise;
- the twin's largest speed of that joint once the two runs differ;
- signature: the fault's own trace in the observer's residual, the largest |r − r of the twin| on
  the faulty joint that lasts N samples, over the band's fault-free level in motion on that joint
  (`FrictionBand.motion`): below 1, the fault moves the residual by less than the model's error
  does in fault-free motion;
- the faulty joint's smallest measured speed over those samples: below the band's velocity, the
  band allows there for friction up to its rest level.

    python scripts/studies/misses.py RUN_DIR [RUN_DIR ...] [--outside]

RUN_DIR: a run of `experiment=robust_<robot>` (e.g. <out>/<robot>-scale/seed<k> of the friction
study). Reproduces: docs/DETECTION.md, "What the presets miss".
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

from friction import scenario_test  # the sibling study's: the run's scenario_test from its cache


def misses(directory: Path, outside: bool = False) -> list[dict]:
    """One row per catalogue fault (`outside`: fault outside the catalogue) of the run's
    scenario_test that changes the motion and that its detector never declares (any alarm from the
    onset on counts as declared, as `missed_any` and `unknown_detected` count)."""
    from fdi import Detector
    for name in ("config.json", "detector.pt"):
        if not (directory / name).is_file():
            raise SystemExit(f"{directory}: no {name}; expected the directory of a finished training run")
    runs = scenario_test(json.loads((directory / "config.json").read_text()))
    detector = Detector.load(directory / "detector.pt")
    band = getattr(detector.residual, "friction_band", None)
    if band is None:
        raise SystemExit(f"{directory}: the detector's residual has no friction band (a robust preset's has)")
    alarms = detector.detect(runs.q, runs.qd, runs.tau).held_alarms()
    raw = detector.residual.with_friction_band(None).residuals(runs.q, runs.qd, runs.tau)
    shows, n = runs.noise_relative_change(), detector.spec.n_consecutive
    monitored = list(detector.spec.joints)
    changed, onsets, rows = runs.changes_motion(shows), runs.onset.tolist(), []
    for b, twin in enumerate(runs.twins().tolist()):
        fault, onset = runs.faults[b], onsets[b]
        if fault is None or bool(runs.fault_class[b] > runs.n_catalogue) != outside or not changed[b]:
            continue
        if bool((alarms[b, onset:] != 0).any()) or twin < 0:
            continue
        j, column = fault.joint, monitored.index(fault.joint)
        speed = runs.qd_true[b, onset + 1:, j].abs()
        apart = (runs.qd_true[b, onset + 1:] - runs.qd_true[twin, onset + 1:]).abs().amax(-1) > shows
        evident = int(apart.int().argmax())
        trace = (raw[b, onset:, column] - raw[twin, onset:, column]).abs().nan_to_num()
        windows = trace.unfold(0, n, 1).min(-1).values
        peak = int(windows.argmax())
        measured = runs.qd[b, onset + peak:onset + peak + n + 1, j].abs().nan_to_num()
        rows.append({"run": b, "fault": fault.name, "onset": onset, "of": runs.intervals,
                     "speed_at_onset": float(runs.qd_true[b, onset, j].abs()),
                     "kind": "held" if bool((speed < shows).all()) else "moving",
                     "twin_speed": float(runs.qd_true[twin, onset + 1 + evident:, j].abs().max()),
                     "signature": float(windows[peak]) / band.motion[column],
                     "speed_at_peak": float(measured.min()), "band_velocity": band.velocity})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--outside", action="store_true", help="the faults outside the catalogue instead")
    args = parser.parse_args()
    found = [(directory, row) for directory in args.runs for row in misses(directory, args.outside)]
    tally = collections.Counter()
    print("| run dir | run | fault | onset | kind | speed at onset (rad/s) | twin's speed after (rad/s) | signature / floor | speed there (rad/s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for directory, row in found:
        tally[row["kind"]] += 1
        tally[row["fault"]] += 1
        tally["below the floor"] += row["signature"] < 1
        tally["late (last third)"] += row["onset"] >= 2 * row["of"] / 3
        tally["above the floor, near rest"] += row["signature"] >= 1 and row["speed_at_peak"] < row["band_velocity"]
        print(f"| {directory} | {row['run']} | {row['fault']} | {row['onset']} of {row['of']} | {row['kind']} | "
              f"{row['speed_at_onset']:.3f} | {row['twin_speed']:.3f} | {row['signature']:.2f} | {row['speed_at_peak']:.3f} |")
    print(f"\nmisses {tally['held'] + tally['moving']}: " + ", ".join(f"{k} {v}" for k, v in sorted(tally.items())))


if __name__ == "__main__":
    main()
