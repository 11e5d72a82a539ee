"""Requirement lists for the Makefile, read from ``pyproject.toml`` (the one place they are
declared), one requirement a line on stdout.

    python tools/requirements.py build             # [build-system] requires (maturin)
    python tools/requirements.py lowest gymnasium  # gymnasium==<the lower bound of its range>

The extras themselves need no helper: ``uv pip install -r pyproject.toml --extra train``.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parent.parent / "pyproject.toml"


def build_requirements(project: dict) -> list[str]:
    """``[build-system] requires``."""
    return list(project["build-system"]["requires"])


def lowest(project: dict, name: str) -> str:
    """``name==X`` for the ``>=X`` bound of ``name`` in ``[project] dependencies``."""
    for req in project["project"]["dependencies"]:
        m = re.match(r"\s*([A-Za-z0-9._-]+)\s*(.*)", req)
        if m and m.group(1).lower() == name.lower():
            low = re.search(r">=\s*([0-9][0-9a-zA-Z.]*)", m.group(2))
            if low is None:
                raise SystemExit(f"{PYPROJECT}: {req!r} has no >= lower bound")
            return f"{m.group(1)}=={low.group(1)}"
    raise SystemExit(f"{PYPROJECT}: {name} is not in [project] dependencies")


def main(argv: list[str]) -> int:
    project = tomllib.loads(PYPROJECT.read_text())
    if argv == ["build"]:
        print("\n".join(build_requirements(project)))
    elif len(argv) == 2 and argv[0] == "lowest":
        print(lowest(project, argv[1]))
    else:
        print(__doc__, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
