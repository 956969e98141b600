"""``python -m chaosplan``: the command line (the ``chaosplan`` script), for a Python whose scripts folder is not on PATH."""

import sys

from chaosplan.cli import main

sys.exit(main())
