"""Output shared by the benchmark scripts: Markdown tables on stdout, one JSON file."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any


def table(header: str, unit: str, rows: Mapping[str, float], fmt: str = ",.0f") -> None:
    """Print ``rows`` as a two-column Markdown table."""
    print(f"\n| {header} | {unit} |\n|---|---|")
    for k, v in rows.items():
        print(f"| {k} | {v:{fmt}} |")


def finish(ratios: Mapping[str, float], out: str | Path, payload: dict[str, Any]) -> None:
    """Print the ratio table and write ``payload`` (with the ratios) to ``out`` as JSON."""
    table("ratio", "value", ratios, ".2f")
    p = Path(out)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({**payload, "ratios": dict(ratios)}, indent=2))
