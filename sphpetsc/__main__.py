"""``python -m sphpetsc CASE.py ...``: see :mod:`sphpetsc.app.cli`."""

import sys

from sphpetsc.app.cli import main

if __name__ == "__main__":
    sys.exit(main())
