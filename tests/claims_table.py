"""Checks of the claims table that ``vdscsm reproduce`` puts at the top of report.md.

The verdicts are recomputed here from ``claims.csv`` (full precision) by rules written out
again, independently of ``analysis.claims.Tolerance``, and compared with both files."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

HEADING = "## The paper's claims against this run"
VERDICTS = {
    "reproduced",
    "NOT reproduced",
    "NOT reproduced: no value in the paper's text",
    "not run",
}


def expected_verdict(row: dict[str, str]) -> str:
    """The verdict that a row of claims.csv must have, from its numbers and tolerance."""
    if not row["values"]:
        return "not run"
    if not row["tolerance_kind"]:
        return "NOT reproduced: no value in the paper's text"
    values = [float(v) for v in row["values"].split(";")]
    papers = [float(v) for v in row["paper_values"].split(";")] if row["paper_values"] else []
    if len(papers) == 1:
        papers *= len(values)
    kind, amount = row["tolerance_kind"], float(row["tolerance_amount"])
    within = []
    for i, value in enumerate(values):
        if math.isnan(value):
            within.append(False)
        elif kind == "relative":
            within.append(abs(value / papers[i] - 1.0) <= amount * (1 + 1e-12))
        elif kind == "absolute":
            within.append(abs(value - papers[i]) <= amount * (1 + 1e-12))
        elif kind == "at least":
            within.append(value >= amount)
        elif kind == "above":
            within.append(value > amount)
        elif kind == "at most":
            within.append(value <= amount)
        elif kind == "below":
            within.append(value < amount)
        elif kind == "decade":
            within.append(amount <= math.log10(value) < amount + 1 if value > 0 else False)
        else:
            raise AssertionError(f"unknown tolerance kind {kind!r}")
    return "reproduced" if all(within) else "NOT reproduced"


def markdown_rows(report: str) -> list[list[str]]:
    """The cells of the claims table's body rows, unescaped."""
    table = report[report.index(HEADING) :].split("\n\n")[2]
    rows = []
    for line in table.splitlines()[2:]:
        cells = re.split(r"(?<!\\)\|", line.strip())[1:-1]
        rows.append([c.strip().replace("\\|", "|") for c in cells])
    return rows


def check_claims_table(out_dir: Path) -> list[dict[str, str]]:
    """Asserts that report.md opens with the claims table, that it and claims.csv agree
    row by row, and that every verdict follows from the row's numbers and tolerance.
    Returns the rows of claims.csv."""
    report = (out_dir / "report.md").read_text()
    headings = [line for line in report.splitlines() if line.startswith("## ")]
    assert headings[0] == HEADING, headings[:2]
    with (out_dir / "claims.csv").open(newline="") as file:
        rows = list(csv.DictReader(file))
    table = markdown_rows(report)
    assert len(table) == len(rows) > 0
    for cells, row in zip(table, rows, strict=True):
        assert len(cells) == 8, cells
        number, _, claim, _, _, tolerance, verdict, _ = cells
        assert number == row["number"] and claim == row["claim"]
        assert verdict.strip("*") == row["verdict"], (row["number"], verdict)
        assert row["verdict"] in VERDICTS
        assert row["verdict"] == expected_verdict(row), row
        # The tolerance is stated in the row whenever there is something to compare.
        assert tolerance == (row["tolerance"] or "-")
        if row["values"]:
            assert len(row["values"].split(";")) == len(row["labels"].split(";"))
    counts = re.search(r"(\d+) of (\d+) claims reproduced; (\d+) not reproduced; (\d+)", report)
    assert counts, "the count of verdicts above the table"
    reproduced, total, not_reproduced, no_value = map(int, counts.groups())
    assert total == len(rows)
    assert reproduced == sum(r["verdict"] == "reproduced" for r in rows)
    assert not_reproduced == sum(r["verdict"] == "NOT reproduced" for r in rows)
    assert no_value == sum(r["verdict"].startswith("NOT reproduced:") for r in rows)
    return rows
