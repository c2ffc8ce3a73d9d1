"""`python -m graspstudio.core` runs the graspstudio command line."""

import sys

from graspstudio.core.cli import main

sys.exit(main())
