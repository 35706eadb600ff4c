"""report.md's table of the paper's claims: present, and every verdict from its numbers."""

import csv
import io
import math

import pytest

from analysis.claims import (
    NO_PAPER_VALUE,
    NOT_REPRODUCED,
    NOT_RUN,
    REPRODUCED,
    UNREADABLE,
    Claim,
    Tolerance,
    paper_claims,
)
from analysis.reproduce import reproduce
from tests.claims_table import check_claims_table, expected_verdict

# The studies that take seconds, not tens of seconds (the simulations are left out).
FAST_STUDIES = [
    "fig04b",
    "fig05",
    "decoupling",
    "friction_hysteresis",
    "fig11",
    "fig12",
    "fig13",
    "fig14",
    "fig15",
    "scaling_law",
    "paper_calibration",
    "grasp",
]


def claim(values, *, tolerance, paper=None, labels=None) -> Claim:
    labels = labels or tuple(f"v{i}" for i in range(len(values) or 1))
    return Claim(
        number=1,
        source="test",
        claim="test",
        paper_text="",
        paper_values=paper,
        labels=labels,
        unit="",
        tolerance=tolerance,
        values=tuple(values),
    )


@pytest.mark.parametrize(
    ("values", "tolerance", "paper", "verdict"),
    [
        ((4.4, 3.6), Tolerance("relative", 0.10), (4.0,), REPRODUCED),
        ((4.41,), Tolerance("relative", 0.10), (4.0,), NOT_REPRODUCED),
        ((3.59, 4.0), Tolerance("relative", 0.10), (4.0,), NOT_REPRODUCED),  # one is enough
        ((495.0, 734.0), Tolerance("relative", 0.25), (109.0, 175.0), NOT_REPRODUCED),
        ((120.0, 190.0), Tolerance("relative", 0.25), (109.0, 175.0), REPRODUCED),
        ((56.0,), Tolerance("absolute", 1.0, "mm"), (55.0,), REPRODUCED),
        ((53.1,), Tolerance("absolute", 1.0, "mm"), (55.0,), NOT_REPRODUCED),
        ((1e5, 9.99e5), Tolerance("decade", 5), None, REPRODUCED),
        ((1e6,), Tolerance("decade", 5), None, NOT_REPRODUCED),
        ((0.0,), Tolerance("at most", 0.0), None, REPRODUCED),
        ((0.0,), Tolerance("above", 0.0), None, NOT_REPRODUCED),
        ((12.0,), Tolerance("below", 12.0), None, NOT_REPRODUCED),
        ((1e3,), Tolerance("at least", 1e3), None, REPRODUCED),
        ((math.nan,), Tolerance("at most", 1.0), None, NOT_REPRODUCED),
        ((1.0,), None, None, NO_PAPER_VALUE),
        ((), Tolerance("at most", 1.0), None, NOT_RUN),
    ],
)
def test_a_verdict_follows_from_the_values_and_the_tolerance(
    values, tolerance, paper, verdict
) -> None:
    row = claim(values, tolerance=tolerance, paper=paper)
    assert row.verdict == verdict
    # The independent rules of tests/claims_table.py agree.
    assert verdict == expected_verdict(
        {
            "values": ";".join(repr(v) for v in values),
            "paper_values": ";".join(repr(v) for v in paper) if paper else "",
            "tolerance_kind": tolerance.kind if tolerance else "",
            "tolerance_amount": repr(tolerance.amount) if tolerance else "",
        }
    )


def test_a_claim_must_be_comparable_as_stated() -> None:
    with pytest.raises(ValueError, match="needs the paper's value"):
        claim((1.0,), tolerance=Tolerance("relative", 0.1))
    with pytest.raises(ValueError, match="values"):
        claim((1.0, 2.0), tolerance=None, labels=("only one",))
    with pytest.raises(ValueError, match="tolerance kind"):
        Tolerance("roughly", 0.1)


def test_report_opens_with_the_claims_table_of_the_studies_that_ran(params, tmp_path) -> None:
    reproduce(params=params, out_dir=tmp_path, only=FAST_STUDIES, progress=io.StringIO())
    rows = check_claims_table(tmp_path)
    by_source = {row["source"]: row for row in rows}
    # The simulated experiments did not run: said so, not left out, not judged.
    assert by_source["Sec. V.B, Fig. 17"]["verdict"] == NOT_RUN
    assert by_source["Sec. V.C, Fig. 20"]["verdict"] == NOT_RUN
    ran = [row for row in rows if row["verdict"] != NOT_RUN]
    assert {row["source"] for row in ran} >= {"Sec. IV.A, Fig. 12", "Sec. V.C, Fig. 21"}
    assert not any(UNREADABLE in row["note"] for row in rows)
    # A claim the paper gives no value for is not counted as reproduced.
    assert by_source["Sec. IV.B, Fig. 14"]["verdict"] == NO_PAPER_VALUE
    # The values are this run's: Fig. 12's growth is its CSV's last over first sample.
    with (tmp_path / "fig12_stiffness_vs_radius_straight.csv").open(newline="") as file:
        fig12 = list(csv.DictReader(file))
    growth = [
        float(fig12[-1][f"k_{a}_eq20_N_per_m"]) / float(fig12[0][f"k_{a}_eq20_N_per_m"])
        for a in "yz"
    ]
    row = next(r for r in rows if r["claim"].startswith("from r = 29.6 to 60 mm at theta ~ 0"))
    assert [float(v) for v in row["values"].split(";")] == pytest.approx(growth, rel=1e-12)


def test_a_csv_that_is_not_as_expected_is_named_in_the_row(params, tmp_path) -> None:
    bad = tmp_path / "fig05_unit_stages.csv"
    bad.write_text("stage,h_mm\nfirst,92\n")
    claims = [c for c in paper_claims(params=params, csv_paths={"fig05": bad}) if c.values]
    assert claims
    for c in claims:
        assert all(math.isnan(v) for v in c.values)
        assert UNREADABLE in c.note
        assert c.verdict != REPRODUCED
