"""`python -m moglow`: the command line (what Lightning's DDP launcher re-runs for the other ranks)."""

import sys

from moglow.cli import main

sys.exit(main())
