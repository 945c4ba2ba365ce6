"""`python -m fdi`: the `fdi` command."""

import sys

from fdi.cli import main

sys.exit(main())
