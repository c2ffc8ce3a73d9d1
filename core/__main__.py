"""`python -m core` runs the graspstudio command line."""

import sys

from core.cli import main

sys.exit(main())
