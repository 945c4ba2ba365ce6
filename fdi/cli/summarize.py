"""`fdi summarize`: rebuild the summary of a sweep directory from its jobs' files, e.g. while it runs
or after a SLURM task was killed (that job shows up as "unfinished").

    fdi summarize outputs/multirun/<time> [more sweep dirs ...]

Writes summary.csv, summary_groups.csv, summary.md and summary_<key>.png into each sweep directory
(see fdi/sweep/), prints the Markdown. Exit status 2 if a directory holds no job, 1 if a job
failed or has not finished.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fdi import sweep


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fdi summarize", description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep_dirs", nargs="+", type=Path, help="sweep directories (hydra.sweep.dir)")
    args = parser.parse_args(argv)
    status = 0
    for sweep_dir in args.sweep_dirs:
        if not sweep_dir.is_dir():
            print(f"{sweep_dir}: not a directory", file=sys.stderr)
            return 2
        jobs = sweep.collect(sweep_dir)
        try:
            files = sweep.summarize(sweep_dir, jobs)
        except FileNotFoundError as err:
            print(err, file=sys.stderr)
            return 2
        print((sweep_dir / f"{sweep.SUMMARY_PREFIX}.md").read_text())
        print("wrote", ", ".join(str(f) for f in files), file=sys.stderr)
        if any(job["status"] != "ok" for job in jobs):
            status = 1
    return status
