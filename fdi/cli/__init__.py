"""The `fdi` command (`python -m fdi` too): one subcommand per tool, each a module of this package
with its own `--help`. `train` is the Hydra app, so its arguments are Hydra overrides; the others
parse their options with argparse, exit 2 with one line on bad input, and work from any directory.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

COMMANDS = {
    "train": "train and evaluate a detector on a simulated arm (the Hydra app: fdi train +robot=puma560 rbf=som)",
    "detect": "run a saved detector on a recording (.npz, .csv, ROS bag): report, figure, diagnostics bag",
    "export": "write a saved detector's monitor step as an ONNX program, run by onnxruntime without fdi",
    "identify": "identify a robot's nominal model from a fault-free recording",
    "summarize": "rebuild the summary of sweep directories from their jobs' files",
}
USAGE = "usage: fdi {" + ",".join(COMMANDS) + "} ...\n\n" + __doc__.strip() + "\n\ncommands:\n" + "\n".join(
    f"  {name:<10} {text}" for name, text in COMMANDS.items()) + "\n\n`fdi COMMAND --help` says more."


def main(argv: Sequence[str] | None = None) -> int:
    """Run the subcommand named by `argv[0]` (default: the process's arguments); its exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(USAGE, file=sys.stdout if argv else sys.stderr)
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"fdi: unknown command {name!r}; choose from {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    command = importlib.import_module(f"fdi.cli.{name}")
    if name == "train":
        command.run(rest)  # Hydra ends the process itself on errors
        return 0
    return command.main(rest)
