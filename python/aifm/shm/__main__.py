"""``python -m aifm.shm {serve,worker,cleanup,info}`` (see :func:`aifm.cli.shm_main`)."""

from __future__ import annotations

import sys

from ..cli import shm_main

if __name__ == "__main__":
    sys.exit(shm_main())
