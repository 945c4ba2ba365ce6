"""`fdi export`: write a saved detector's monitor step as an ONNX program (`Detector.export`):
onnxruntime steps it one sample at a time without fdi or Python, with the detector's metadata in
the file (docs/detector.md).

    fdi export DETECTOR.pt OUT.onnx [--overwrite]

Written atomically, refused if OUT exists unless --overwrite; exit status 2 with one line on bad
input (a missing or foreign detector file, a residual generator that has no program).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fdi export", description=__doc__.split("\n\n")[0])
    parser.add_argument("detector", type=Path, help="detector.pt written by the training pipeline")
    parser.add_argument("out", type=Path, help="the program file to write (.onnx)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing OUT")
    args = parser.parse_args(argv)
    from fdi.detect.detector import Detector  # after parsing: --help stays fast
    try:
        if args.out.exists() and not args.overwrite:
            raise FileExistsError(f"{args.out} exists; choose another OUT or pass --overwrite")
        Detector.load(args.detector).export(args.out)
    except (OSError, ValueError) as err:
        print(f"fdi export: error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {args.out}")
    return 0
