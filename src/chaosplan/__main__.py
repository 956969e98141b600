"""``python -m chaosplan``: the command line (the ``chaosplan`` script), for a Python whose scripts folder is not on PATH."""

import sys

from chaosplan.cli import main

if __name__ == "__main__":  # imported (a walk over the package's modules), it runs nothing
    sys.exit(main())
