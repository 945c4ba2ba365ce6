"""The friction study of docs/DETECTION.md: friction law of the test plant × friction band × robot.

Each case trains `experiment=robust_<robot>` with `residual.friction_band.mode=<band>` at each seed
(or reads the run if it finished), then evaluates the detector on its `scenario_test` simulated
again with every test plant friction law: `tanh` (the models' own smooth law), `sign`,
`stick_slip` and `mixed` (the preset's: sign or stick-slip drawn per trajectory). Prints, per
case and law, the means over the seeds of the false-alarm runs, the missed and right-first
catalogue faults and the detected faults outside the catalogue (over the faults that change the
motion by more than 3 × the velocity noise), and the median delay from the fault's onset and from
where it has changed the motion by that much.

    python scripts/studies/friction.py --out outputs/friction_study [--seeds 1 2 3 4 5]
        [--robots puma560 twolink] [--bands scale none deadzone] [--laws tanh sign stick_slip mixed]

Run directories are <out>/<robot>-<band>/seed<k>; a finished one is read, not run again.

Reproduces: docs/DETECTION.md, "Friction near rest", the table of "Results (test seeds 1-5)". The
default study trains 30 runs; how long: docs/benchmarks.md#studies.
"""

from __future__ import annotations

import argparse
import json
import statistics
import warnings
from pathlib import Path

from detection import train  # the sibling study's runner: a finished run directory is read, not run again

ROOT = Path(__file__).resolve().parents[2]
LAW_KEYS = ("friction_law", "static_friction", "stribeck_velocity")


def scenario_test(cfg: dict):
    """The `scenario_test` runs of a run's composed config, from the run's simulation cache."""
    from fdi import datasets
    from fdi.pipeline import cache_root
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # saturated torques of faulty runs
        root = cache_root(cfg)
        return datasets.make_split(cfg["robot"], "scenario_test", seed=cfg["seed"], cache_dir=root and root / "sim")


def evaluate(directory: Path, law: str) -> dict:
    """`fdi.pipeline.split_metrics` of the run's detector on its scenario_test with the plant law `law`."""
    from fdi import Detector
    from fdi.pipeline import split_metrics
    cfg = json.loads((directory / "config.json").read_text())
    plant = cfg["robot"]["data"]["scenario_test"].setdefault("plant", {})
    if law == "tanh":
        for key in LAW_KEYS:
            plant.pop(key, None)
    elif law != "mixed":
        plant["friction_law"] = law
    return split_metrics(Detector.load(directory / "detector.pt"), scenario_test(cfg))


def share(metrics: list[dict], count: str, total: str) -> str:
    values = [m[count] / m[total] * 100 for m in metrics if m[total]]
    return f"{statistics.mean(values):.1f}" if values else "–"


def mean(metrics: list[dict], key: str) -> str:
    values = [m[key] for m in metrics if m[key] is not None]
    return f"{statistics.mean(values):.1f}" if values else "–"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "outputs" / "friction_study")
    parser.add_argument("--robots", nargs="+", default=["puma560", "twolink"])
    parser.add_argument("--bands", nargs="+", default=["scale", "none", "deadzone"])
    parser.add_argument("--laws", nargs="+", default=["tanh", "sign", "stick_slip", "mixed"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3, 4, 5])
    args = parser.parse_args()

    print(f"seeds {args.seeds}: means over the seeds that finished (n); % of runs for false alarms, of the "
          "catalogue faults that change the motion for missed and right first, of the faults outside it for unknown\n")
    print("| robot | band | test plant law | n | FA % runs | missed % | right first % | unknown % | delay median "
          "| from evidence |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for robot in args.robots:
        for band in args.bands:
            dirs = [args.out / f"{robot}-{band}" / f"seed{s}" for s in args.seeds]
            dirs = [d for d, s in zip(dirs, args.seeds)
                    if train(d, [f"experiment=robust_{robot}", f"residual.friction_band.mode={band}", f"seed={s}",
                                 "threads=1"]) is not None]
            for law in args.laws:
                ms = [evaluate(d, law) for d in dirs]
                print(f"| {robot} | {band} | {law} | {len(ms)} | {share(ms, 'false_alarm_runs', 'runs')} | "
                      f"{share(ms, 'missed_any', 'catalogue_runs')} | {share(ms, 'first_right', 'catalogue_runs')} | "
                      f"{share(ms, 'unknown_detected', 'unknown_runs')} | "
                      f"{mean(ms, 'delay_median_samples')} | {mean(ms, 'delay_from_evidence_median_samples')} |",
                      flush=True)


if __name__ == "__main__":
    main()
