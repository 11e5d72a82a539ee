"""``python -m aifm``: the ``aifm`` command line (see :mod:`aifm.cli`)."""

from __future__ import annotations

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
