"""``python -m aifm.shm {serve,worker,cleanup,info}``."""

from __future__ import annotations

import sys

from .vector import main

if __name__ == "__main__":
    sys.exit(main())
