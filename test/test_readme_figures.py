"""The README's tables against the scripts that print them (issue 12): a published figure that moves by more than
its printed precision, in either direction or in sign, fails here."""

from __future__ import annotations

from pathlib import Path

import closed_loop_table  # benchmarks/ (conftest puts it on the path)
import frequency_table
import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_table(header: str) -> list[str]:
    """The README's markdown table that starts with ``header``, line by line."""
    lines = (ROOT / "README.md").read_text().splitlines()
    start = lines.index(header)
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return lines[start:end]


@pytest.fixture(scope="module")
def closed_loop():
    return closed_loop_table


def test_the_closed_loop_table_is_what_the_code_computes(closed_loop):
    published = readme_table(closed_loop.HEADER)
    computed = closed_loop.table()
    assert len(published) == len(computed)
    for got, want in zip(published, computed, strict=True):
        assert got == want, f"README:\n{got}\nbenchmarks/closed_loop_table.py:\n{want}"


def test_the_closed_loop_paragraph_is_what_the_code_computes(closed_loop):
    text = (ROOT / "README.md").read_text()
    start = text.index("The current limit (")
    published = text[start:text.index("\n\n", start)]
    assert " ".join(published.split()) == " ".join(closed_loop.paragraph().split())


def test_the_frequency_table_is_what_the_code_computes():
    assert readme_table(frequency_table.HEADER) == frequency_table.table()


@pytest.mark.parametrize("value, text", [(0.44449, "0.44"), (0.0751, "0.075"), (145.4, "145"), (16.03, "16")])
def test_two_significant_figures(closed_loop, value, text):
    assert closed_loop.sig(value) == text


@pytest.mark.parametrize("gain, text", [(1.00003, "1.00003"), (0.99997, "0.99997"), (1 + 3e-8, "1.0000000"),
                                        (1 + 6.4e-7, "1.0000006"), (1 - 6.4e-7, "0.9999994")])
def test_a_gain_shows_the_sign_of_its_deviation(closed_loop, gain, text):
    assert closed_loop.gain_text(gain) == text
