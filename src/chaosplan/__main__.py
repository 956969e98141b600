"""``python -m chaosplan``: the command line (the ``chaosplan`` script), for a Python whose scripts folder is not on PATH."""

from chaosplan.cli import entry

if __name__ == "__main__":  # imported (a walk over the package's modules), it runs nothing
    entry()
