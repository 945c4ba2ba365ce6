"""Train and evaluate the FDI detector on a simulated arm: the app of `fdi train` (fdi/cli/train.py).

    python scripts/train.py +robot=puma560 rbf=som
"""

import sys

from fdi.cli.train import run

if __name__ == "__main__":
    run(sys.argv[1:])
