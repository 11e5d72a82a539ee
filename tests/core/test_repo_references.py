"""Every reference in the repository resolves inside it (issue 13): no source comment or document
cites the team's reference note (``physics.md §x.y``), its research notes (``research/*.md``) or
the read-only ``shared/`` folder, which are not shipped. ``docs/model.md`` §14 (the map from the
note's sections to the model page) and the ``docs/physics.md`` redirect are the two places
allowed to name the note."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ALLOWED = {"docs/model.md", "docs/physics.md", "tests/core/test_repo_references.py"}
OUTSIDE = re.compile(
    r"physics\.md\s*§|research/[a-z_0-9]+\.md|\.\./shared/|\bshared/(?:research|reference)/"
    r"|\breference/[a-z_]+_proto\b"
)


def test_no_reference_points_outside_the_repository() -> None:
    files = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    hits = []
    for rel in files:
        if rel in ALLOWED or not rel.endswith((".rs", ".py", ".md", ".toml", ".pyi", ".yml")):
            continue
        text = (ROOT / rel).read_text(encoding="utf-8", errors="replace")
        for n, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line):
                hits.append(f"{rel}:{n}: {line.strip()}")
    assert not hits, "references outside the repository:\n" + "\n".join(hits)
