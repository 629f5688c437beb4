"""Reading the repository's markdown as the tests that hold its figures do."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def prose(path: str = "README.md") -> str:
    """A markdown file of the repository with its line breaks and runs of spaces as single spaces."""
    return " ".join((ROOT / path).read_text().split())


def readme_table(header: str) -> list[str]:
    """The README's markdown table that starts with ``header``, line by line."""
    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index(header)
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[start:end]
