"""``python -m lanebench`` runs the command-line interface."""

import sys

from lanebench.cli import main

sys.exit(main())
