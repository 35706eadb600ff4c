"""The table at the top of ``report.md``: each claim of the paper, the value this run
computed for it, the tolerance it is judged by, and whether it is reproduced.

Every project value is read from the CSV that its study wrote in this run, the data files
next to the report, so the table says what those files say and nothing else. A claim whose
study did not run (``vdscsm reproduce --only``) is listed as "not run".

Readings:

- The paper's "400 %" (stiffness) and "200 %" (diameter) are ratios of 4 and 2, as the
  conventions note reads them: (60 / 29.6)^2 = 4.1 is its "approximately 400 %".
- Where the paper's value is only drawn in a figure (Figs. 5, 14, 15, 19) or given nowhere
  (the course of a diameter change), there is nothing to compare: the row says so and
  counts as not reproduced, with this run's values beside it.
- Each tolerance is stated in its row. They are this project's judgement of the paper's
  wording: "about" or "approximately" is 10 %, a stated radius is to 1 mm, "very small"
  is 5 %.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from analysis.demonstrations import (
    DEFAULT_CLEARANCE_M,
    DEFAULT_FRICTION,
    PAPER_RING_RADII_M,
    RING_X_M,
)
from analysis.diameter_change import END_RADIUS_M
from analysis.load_tests import CONTROLLED_SETTLE_S, LOAD_TEST_CASES, PAPER_PEAK_CURRENTS_A
from analysis.output import write_csv
from vdscsm_drake.params import Params
from vdscsm_drake.unit_conversions import A_TO_MA, KG_TO_G, M_TO_MM

REPRODUCED = "reproduced"
NOT_REPRODUCED = "NOT reproduced"
NO_PAPER_VALUE = "NOT reproduced: no value in the paper's text"
NOT_RUN = "not run"
VERDICTS = (REPRODUCED, NOT_REPRODUCED, NO_PAPER_VALUE, NOT_RUN)
# The note of a claim whose value could not be read from its study's CSV.
UNREADABLE = "could not read this run's value"
# The table's file next to report.md, at full precision.
CLAIMS_CSV = "claims.csv"
# The cup of the grasp claim (the paper gives no mass).
GRASP_CUP_MASS_G = 100.0

# Widens the relative and absolute bounds by round-off only: 4.4 is within 10 % of 4.
_INCLUSIVE = 1 + 1e-12
# Kinds of tolerance; the first two compare with the paper's value, the rest are bounds.
TOLERANCE_KINDS = ("relative", "absolute", "at least", "above", "at most", "below", "decade")


@dataclass(frozen=True)
class Tolerance:
    """How close a value must be to count as reproduced.

    ``relative``: |value - paper| <= amount |paper|; ``absolute``: |value - paper| <=
    amount; ``at least`` / ``above`` / ``at most`` / ``below``: value >= / > / <= / < amount;
    ``decade``: 10^amount <= value < 10^(amount + 1) (the paper's "n orders of magnitude").
    A NaN value is never within a tolerance.
    """

    kind: str
    amount: float
    unit: str = ""

    def __post_init__(self) -> None:
        if self.kind not in TOLERANCE_KINDS:
            raise ValueError(f"tolerance kind {self.kind!r}: use one of {TOLERANCE_KINDS}")

    @property
    def compares_with_paper(self) -> bool:
        return self.kind in ("relative", "absolute")

    def accepts(self, value: float, paper: float | None) -> bool:
        if self.compares_with_paper and paper is None:
            raise ValueError(f"a {self.kind} tolerance needs the paper's value")
        if math.isnan(value):
            return False
        match self.kind:
            case "relative":  # the bounds are inclusive, also after round-off
                return abs(value - paper) <= self.amount * abs(paper) * _INCLUSIVE
            case "absolute":
                return abs(value - paper) <= self.amount * _INCLUSIVE
            case "at least":
                return value >= self.amount
            case "above":
                return value > self.amount
            case "at most":
                return value <= self.amount
            case "below":
                return value < self.amount
            case _:  # decade
                return 10.0**self.amount <= value < 10.0 ** (self.amount + 1)

    def text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        match self.kind:
            case "relative":
                return f"within {self.amount:.0%} of the paper's"
            case "absolute":
                return f"within {self.amount:g}{unit} of the paper's"
            case "at least":
                return f"each >= {self.amount:g}{unit}"
            case "above":
                return f"each > {self.amount:g}{unit}"
            case "at most":
                return f"each <= {self.amount:g}{unit}"
            case "below":
                return f"each < {self.amount:g}{unit}"
            case _:
                return f"each in [1e{self.amount:g}, 1e{self.amount + 1:g})"


@dataclass(frozen=True)
class Claim:
    """One row of the table."""

    number: int
    source: str  # where in the paper, e.g. "Sec. IV.A, Fig. 12"
    claim: str  # what the paper says, in words
    paper_text: str  # the paper's value as the row compares it
    paper_values: tuple[float, ...] | None  # one for all values, or one per value; None: none
    labels: tuple[str, ...]  # what each of this run's values is
    unit: str
    tolerance: Tolerance | None  # None: nothing to compare with
    values: tuple[float, ...]  # this run's; empty when its study did not run
    note: str = ""

    def __post_init__(self) -> None:
        if self.values and len(self.values) != len(self.labels):
            raise ValueError(
                f"claim {self.number}: {len(self.values)} values, labels {self.labels}"
            )
        if self.paper_values is not None and len(self.paper_values) not in (1, len(self.labels)):
            raise ValueError(f"claim {self.number}: paper values {self.paper_values}")
        needs_paper = self.tolerance is not None and self.tolerance.compares_with_paper
        if needs_paper and self.paper_values is None:
            raise ValueError(f"claim {self.number}: its tolerance needs the paper's value")

    def paper_value(self, index: int) -> float | None:
        if self.paper_values is None:
            return None
        return self.paper_values[0 if len(self.paper_values) == 1 else index]

    @property
    def verdict(self) -> str:
        if not self.values:
            return NOT_RUN
        if self.tolerance is None:
            return NO_PAPER_VALUE
        within = all(
            self.tolerance.accepts(value, self.paper_value(i))
            for i, value in enumerate(self.values)
        )
        return REPRODUCED if within else NOT_REPRODUCED

    def values_text(self) -> str:
        if not self.values:
            return "-"
        unit = f" {self.unit}" if self.unit else ""
        pairs = zip(self.labels, self.values, strict=True)
        return "; ".join(f"{label} {_number(value)}" for label, value in pairs) + unit


def _number(value: float) -> str:
    """Three significant digits; round-off below 5e-7 shows as 0 (claims.csv has it all)."""
    if math.isnan(value):
        return "NaN"
    return "0" if abs(value) < 5e-7 else f"{value:.3g}"


class _Table:
    """One study's CSV: columns by name, rows selected by the values of other columns."""

    def __init__(self, path: Path) -> None:
        with path.open(newline="") as file:
            self.rows = list(csv.DictReader(file))

    def where(self, **equal: object) -> _Table:
        picked = _Table.__new__(_Table)
        picked.rows = [row for row in self.rows if all(_same(row[k], v) for k, v in equal.items())]
        return picked

    def column(self, name: str) -> np.ndarray:
        return np.array([float(row[name]) for row in self.rows])

    def distinct(self, name: str) -> list[str]:
        return list(dict.fromkeys(row[name] for row in self.rows))


def _same(text: str, value: object) -> bool:
    if isinstance(value, str):
        return text == value
    return math.isclose(float(text), float(value), rel_tol=1e-9, abs_tol=1e-9)


Tables = Mapping[str, _Table]


@dataclass(frozen=True)
class _Spec:
    """A claim before the run: ``values`` and ``note`` read the run's tables."""

    studies: tuple[str, ...]  # whose CSVs the values come from
    source: str
    claim: str
    paper_text: str
    labels: tuple[str, ...]
    values: Callable[[Tables], Sequence[float]]
    paper_values: tuple[float, ...] | None = None
    unit: str = ""
    tolerance: Tolerance | None = None
    note: Callable[[Tables], str] | str = ""


def paper_claims(*, params: Params, csv_paths: Mapping[str, Path]) -> list[Claim]:
    """Every claim, with this run's values from the CSVs of the studies that ran
    (``csv_paths``: study key -> the CSV it wrote)."""
    tables = {key: _Table(path) for key, path in csv_paths.items()}
    claims = []
    for number, spec in enumerate(_specs(params), start=1):
        values, note = (), spec.note if isinstance(spec.note, str) else ""
        if all(study in tables for study in spec.studies):
            try:
                values = tuple(float(v) for v in spec.values(tables))
                note = spec.note(tables) if callable(spec.note) else spec.note
            except (KeyError, IndexError, ValueError) as error:  # a CSV not as expected
                values = (math.nan,) * len(spec.labels)
                note = f"{UNREADABLE}: {type(error).__name__} {error}"
        claims.append(
            Claim(
                number=number,
                source=spec.source,
                claim=spec.claim,
                paper_text=spec.paper_text,
                paper_values=spec.paper_values,
                labels=spec.labels,
                unit=spec.unit,
                tolerance=spec.tolerance,
                values=values,
                note=note,
            )
        )
    return claims


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The table, with a count of the verdicts above it."""
    counts = {v: sum(c.verdict == v for c in claims) for v in VERDICTS}
    lines = [
        "## The paper's claims against this run",
        "",
        f"{counts[REPRODUCED]} of {len(claims)} claims reproduced;"
        f" {counts[NOT_REPRODUCED]} not reproduced;"
        f" {counts[NO_PAPER_VALUE]} without a value in the paper's text to compare with"
        + (f"; {counts[NOT_RUN]} not run (their studies were left out)" if counts[NOT_RUN] else "")
        + f". This run's values come from the CSVs below (full precision: `{CLAIMS_CSV}`);"
        " each verdict follows from them and the tolerance in its row. Ratios of 4 and 2"
        ' stand for the paper\'s "400 %" and "200 %". The tolerances are this project\'s'
        ' reading of the paper\'s wording ("about" is 10 %, a radius it sets is to 1 mm,'
        ' "very small" is 5 %); where the paper gives a value only in a plot, or nowhere,'
        " there is nothing to compare with, and the row says so.",
        "",
        "| # | where in the paper | claim | paper's value | this run | tolerance | verdict"
        " | note |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in claims:
        cells = [
            str(c.number),
            c.source,
            c.claim,
            c.paper_text,
            c.values_text(),
            c.tolerance.text() if c.tolerance else "-",
            f"**{c.verdict}**" if c.verdict != REPRODUCED else c.verdict,
            c.note,
        ]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(lines) + "\n"


CLAIMS_CSV_HEADER = (
    "number",
    "source",
    "claim",
    "paper_text",
    "paper_values",
    "labels",
    "values",
    "unit",
    "tolerance_kind",
    "tolerance_amount",
    "tolerance",
    "verdict",
    "note",
)


def write_claims_csv(path: Path, claims: Sequence[Claim]) -> Path:
    """The table with full-precision values (lists joined by ';'), for checking verdicts."""

    def joined(values: Sequence[object] | None) -> str:
        return (
            ""
            if values is None
            else ";".join(repr(v) if isinstance(v, float) else str(v) for v in values)
        )

    return write_csv(
        path,
        header=CLAIMS_CSV_HEADER,
        rows=(
            (
                c.number,
                c.source,
                c.claim,
                c.paper_text,
                joined(c.paper_values),
                joined(c.labels),
                joined(c.values),
                c.unit,
                c.tolerance.kind if c.tolerance else "",
                repr(c.tolerance.amount) if c.tolerance else "",
                c.tolerance.text() if c.tolerance else "",
                c.verdict,
                c.note,
            )
            for c in claims
        ),
    )


# --- the claims ------------------------------------------------------------------------


def _growth(table: _Table, axes: str) -> list[float]:
    return [
        table.column(f"k_{a}_eq20_N_per_m")[-1] / table.column(f"k_{a}_eq20_N_per_m")[0]
        for a in axes
    ]


def _angle_change_percent(table: _Table) -> list[float]:
    return [100 * (g - 1) for g in _growth(table, "xyz")]


def _angle_ends(table: _Table) -> list[float]:
    return [table.column(f"k_{a}_eq20_N_per_m")[i] for a in "xyz" for i in (0, -1)]


def _slopes(table: _Table, theta_deg: float) -> list[float]:
    inset = table.distinct("hole_inset_mm")[0]  # the configured inset comes first
    law = table.where(hole_inset_mm=float(inset))
    thetas = law.column("theta_deg")
    row = law.where(theta_deg=float(thetas[np.argmin(np.abs(thetas - theta_deg))]))
    return [row.column(f"slope_vs_radius_{a}")[0] for a in "xyz"]


def _load_case(tables: Tables, radius_m: float, mass_kg: float) -> _Table:
    return tables["load_test"].where(radius_mm=radius_m * M_TO_MM, mass_g=mass_kg * KG_TO_G)


def _peak_current_mA(case: _Table, num_cables: int) -> float:
    return max(case.column(f"current_{i + 1}_mA").max() for i in range(num_cables))


def _settled_current_mA(case: _Table, num_cables: int) -> float:
    return max(case.column(f"current_{i + 1}_mA")[-1] for i in range(num_cables))


def _decoupling(tables: Tables, *, bent: bool, synchronous: bool) -> _Table:
    table = tables["decoupling"]
    pose = next(p for p in table.distinct("pose") if p.startswith("bent") == bent)
    return table.where(pose=pose, synchronous=str(synchronous))


def _xi_growth_deg(tables: Tables, *, synchronous: bool) -> list[float]:
    return [
        float(np.max(xi - xi[0]))
        for xi in (
            _decoupling(tables, bent=bent, synchronous=synchronous).column("xi_max_deg")
            for bent in (False, True)
        )
    ]


def _length_change_mm(tables: Tables, *, bent: bool, synchronous: bool) -> float:
    table = _decoupling(tables, bent=bent, synchronous=synchronous)
    return float(table.column("max_cable_length_change_mm").max())


def _fig11_ratios(tables: Tables, sweep: str, bending: str) -> np.ndarray:
    table = tables["fig11"].where(sweep=sweep)
    by = "dr_N" if sweep == "radius" else "dtheta_N_m"
    return np.abs(table.column(f"dEa_{by}")) / np.abs(table.column(f"{bending}_{by}"))


def _at_ring(tables: Tables, ring: int) -> float:
    table = tables["apertures"]
    x = table.column("end_x_mm")
    passed = np.flatnonzero(x >= RING_X_M[ring] * M_TO_MM - 1e-9)
    return float(table.column("radius_mm")[passed[0]]) if passed.size else math.nan


def _diameter_change(tables: Tables) -> tuple[float, float, float, float]:
    """(time from the command to within 0.1 mm of the end radius [s], end z before and at
    the end [mm], the final radius's distance from the commanded one [mm])."""
    table = tables["diameter_change"]
    t, command = table.column("time_s"), table.column("radius_command_mm")
    radius, z = table.column("radius_mm"), table.column("end_z_mm")
    target = END_RADIUS_M * M_TO_MM
    after = command == target
    near = after & (np.abs(radius - target) < 0.1)
    commanded_at = t[after][0] if after.any() else math.nan
    reached = t[near][0] - commanded_at if near.any() else math.nan
    before = z[~after][-1] if (~after).any() else math.nan
    return reached, before, z[-1], abs(radius[-1] - target)


def _grasp(tables: Tables, column: str) -> float:
    return float(tables["grasp"].where(cup_mass_g=GRASP_CUP_MASS_G).column(column)[0])


def _specs(params: Params) -> list[_Spec]:
    num_cables = 3 * params.chain.num_segments
    light, heavy = LOAD_TEST_CASES[0], LOAD_TEST_CASES[-1]
    cases = tuple(f"{r * M_TO_MM:.0f} mm + {m * KG_TO_G:.0f} g" for r, m in LOAD_TEST_CASES)
    radii3 = ("30 mm", "40 mm", "50 mm")
    limit_mA = params.station.drive_current_limit_A * A_TO_MA
    rings = tuple(f"{r * M_TO_MM:.0f} mm ring" for r in PAPER_RING_RADII_M)

    def ring_note(ring: int) -> Callable[[Tables], str]:
        cap = min(PAPER_RING_RADII_M[ring] - DEFAULT_CLEARANCE_M, params.unit.radius_max_m)
        return lambda _: (
            f"the planner's stiffest held radius under the cap {cap * M_TO_MM:.0f} mm"
            f" (ring less {DEFAULT_CLEARANCE_M * M_TO_MM:.0f} mm clearance, at most r_max);"
            " the paper's radius is a setting, not an optimum"
        )

    return [
        _Spec(
            studies=("fig04b",),
            source="Sec. II.B, eq. (1)",
            claim="with l = 50 mm, b = 10 mm the unit opens (h = 0) to r = 60 mm, the top of"
            " the range 29.6-60 mm",
            paper_text="60 mm",
            paper_values=(60.0,),
            labels=("r(h = 0)",),
            unit="mm",
            tolerance=Tolerance("absolute", 0.05, "mm"),
            values=lambda t: [
                t["fig04b"]
                .where(rod_length_mm=params.unit.rod_length_m * M_TO_MM, h_mm=0.0)
                .column("radius_mm")[0]
            ],
        ),
        _Spec(
            studies=("fig04b",),
            source="Sec. II.B, Fig. 4(b)",
            claim="longer rods give larger radii",
            paper_text="r grows with l",
            labels=("smallest rise of r(h = 0) between neighbouring l",),
            unit="mm",
            tolerance=Tolerance("above", 0.0, "mm"),
            values=lambda t: [np.diff(t["fig04b"].where(h_mm=0.0).column("radius_mm")).min()],
        ),
        _Spec(
            studies=("fig05",),
            source="Abstract; Sec. V",
            claim="the outer diameter varies by 200 %",
            paper_text="ratio 2",
            paper_values=(2.0,),
            labels=("r_max / r_min",),
            tolerance=Tolerance("relative", 0.05),
            values=lambda t: [
                t["fig05"].column("radius_mm")[-1] / t["fig05"].column("radius_mm")[0]
            ],
            note="the configured range, the paper's 29.6-60 mm",
        ),
        _Spec(
            studies=("fig05",),
            source="Sec. II.B, Fig. 5",
            claim="the measured profiles of three stages agree with eq. (1)",
            paper_text="drawn in Fig. 5 only",
            labels=("first", "second", "third"),
            unit="mm",
            values=lambda t: t["fig05"].column("radius_mm"),
            note="this run: eq. (1) at the ends and the middle of the range",
        ),
        _Spec(
            studies=("decoupling",),
            source="Sec. II.A, II.C",
            claim="the synchronous mechanism keeps the cable-to-hole angle xi from growing"
            " with the radius",
            paper_text="no growth",
            labels=("straight", "bent pi/18"),
            unit="deg",
            tolerance=Tolerance("at most", 0.1, "deg"),
            values=lambda t: _xi_growth_deg(t, synchronous=True),
            note=lambda t: (
                "with a fixed exit radius xi grows by "
                + " and ".join(f"{g:.1f}" for g in _xi_growth_deg(t, synchronous=False))
                + " deg"
            ),
        ),
        _Spec(
            studies=("decoupling",),
            source="Sec. II.A, II.C",
            claim="a radius change moves no cable (straight pose)",
            paper_text="no coupling",
            labels=("largest length change",),
            unit="mm",
            tolerance=Tolerance("at most", 0.01, "mm"),
            values=lambda t: [_length_change_mm(t, bent=False, synchronous=True)],
            note=lambda t: (
                f"fixed exit radius: {_length_change_mm(t, bent=False, synchronous=False):.2f} mm"
            ),
        ),
        _Spec(
            studies=("decoupling",),
            source="Sec. II.A, II.C",
            claim="a radius change moves no cable (bent pose, theta = pi/18)",
            paper_text="no coupling",
            labels=("largest length change",),
            unit="mm",
            tolerance=Tolerance("at most", 0.01, "mm"),
            values=lambda t: [_length_change_mm(t, bent=True, synchronous=True)],
            note=lambda t: (
                "fixed exit radius:"
                f" {_length_change_mm(t, bent=True, synchronous=False):.2f} mm; what remains is"
                " the bent spans' own dependence on r_c, which the controller's cable model"
                " accounts for"
            ),
        ),
        _Spec(
            studies=("fig11",),
            source="Sec. III.C, Fig. 11(a, b)",
            claim="against r, the springs' axial generalized force exceeds the bending one by"
            " five orders of magnitude",
            paper_text="1e5",
            labels=("smallest", "largest"),
            tolerance=Tolerance("decade", 5),
            values=lambda t: [f(_fig11_ratios(t, "radius", "dEb")) for f in (np.min, np.max)],
            note="|Q_a / Q_b| with the arc-excess reading of E_b; the paper gives no formula,"
            " and this reading makes Q_b small by construction",
        ),
        _Spec(
            studies=("fig11",),
            source="Sec. III.C, Fig. 11(c, d)",
            claim="against theta, the same five orders of magnitude",
            paper_text="1e5",
            labels=("smallest", "largest"),
            tolerance=Tolerance("decade", 5),
            values=lambda t: [f(_fig11_ratios(t, "angle", "dEb")) for f in (np.min, np.max)],
            note="|Q_a / Q_b| falls as 1 / theta^2 over theta = 1-15 deg (arc-excess reading)",
        ),
        _Spec(
            studies=("fig11",),
            source="Sec. III.C, Fig. 11",
            claim="the same, with a beam reading of K_b (the spring as a cantilever)",
            paper_text="1e5",
            labels=("smallest", "largest"),
            tolerance=Tolerance("decade", 5),
            values=lambda t: [
                f(np.concatenate([_fig11_ratios(t, s, "dEb_beam") for s in ("radius", "angle")]))
                for f in (np.min, np.max)
            ],
            note="with this reading bending is not negligible: dropping T_b rests on the E_b"
            " the paper used",
        ),
        _Spec(
            studies=("fig12",),
            source="Sec. IV.A, Fig. 12",
            claim="at theta ~ 0 the stiffness along X approaches infinity (singular pose)",
            paper_text="-> infinity",
            labels=("smallest K_X / max(K_Y, K_Z)",),
            tolerance=Tolerance("at least", 1e3),
            values=lambda t: [
                np.min(
                    t["fig12"].column("k_x_eq20_N_per_m")
                    / np.maximum(
                        t["fig12"].column("k_y_eq20_N_per_m"),
                        t["fig12"].column("k_z_eq20_N_per_m"),
                    )
                )
            ],
        ),
        _Spec(
            studies=("fig12",),
            source="Sec. IV.A, Fig. 12",
            claim="from r = 29.6 to 60 mm at theta ~ 0, the stiffness along Y and Z grows by"
            " about 400 %",
            paper_text="ratio 4",
            paper_values=(4.0,),
            labels=("Y", "Z"),
            tolerance=Tolerance("relative", 0.10),
            values=lambda t: _growth(t["fig12"], "yz"),
            note="(r_max / r_min)^2 = "
            f"{(params.unit.radius_max_m / params.unit.radius_min_m) ** 2:.2f}; eq. (20)",
        ),
        _Spec(
            studies=("fig13",),
            source="Sec. IV.A, Fig. 13",
            claim="from r = 29.6 to 60 mm at theta = pi/18, the stiffness grows by about"
            " 400 % in all directions",
            paper_text="ratio 4",
            paper_values=(4.0,),
            labels=("X", "Y", "Z"),
            tolerance=Tolerance("relative", 0.10),
            values=lambda t: _growth(t["fig13"], "xyz"),
            note="eq. (20)",
        ),
        _Spec(
            studies=("fig14",),
            source="Sec. IV.B, Fig. 14",
            claim="the stiffness along X, Y, Z from theta = 5 to 15 deg at r = 30 mm",
            paper_text="drawn in Fig. 14 only",
            labels=("X(5 deg)", "X(15 deg)", "Y(5 deg)", "Y(15 deg)", "Z(5 deg)", "Z(15 deg)"),
            unit="N/m",
            values=lambda t: _angle_ends(t["fig14"]),
            note="eq. (20)",
        ),
        _Spec(
            studies=("fig15",),
            source="Sec. IV.B, Fig. 15",
            claim="the stiffness along X, Y, Z from theta = 5 to 15 deg at r = 45 mm",
            paper_text="drawn in Fig. 15 only",
            labels=("X(5 deg)", "X(15 deg)", "Y(5 deg)", "Y(15 deg)", "Z(5 deg)", "Z(15 deg)"),
            unit="N/m",
            values=lambda t: _angle_ends(t["fig15"]),
            note="eq. (20)",
        ),
        _Spec(
            studies=("fig14", "fig15"),
            source="Sec. IV.B, conclusion 2",
            claim="the end stiffness rises with the joint angle (positively correlated),"
            " theta = 5 to 15 deg",
            paper_text="rises",
            labels=("X 30 mm", "Y 30 mm", "Z 30 mm", "X 45 mm", "Y 45 mm", "Z 45 mm"),
            unit="%",
            tolerance=Tolerance("above", 0.0, "%"),
            values=lambda t: _angle_change_percent(t["fig14"]) + _angle_change_percent(t["fig15"]),
            note="change of eq. (20) from 5 to 15 deg; Y and Z rise, X falls",
        ),
        _Spec(
            studies=("fig12", "fig13", "fig14", "fig15"),
            source="Sec. III.C, eq. (19)-(20)",
            claim="the Hessian terms that eq. (20) drops are very small",
            paper_text="very small",
            labels=("Fig. 12", "Fig. 13", "Fig. 14", "Fig. 15"),
            tolerance=Tolerance("at most", 0.05),
            values=lambda t: [
                t[f].column("dropped_term_ratio").max()
                for f in ("fig12", "fig13", "fig14", "fig15")
            ],
            note="largest relative change of joint stiffness they make, no gravity, tensions"
            " holding the bend; small only near the straight pose",
        ),
        *(
            _Spec(
                studies=("scaling_law",),
                source="Sec. IV, conclusion 1; abstract",
                claim="the stiffness ratio is about the square of the diameter ratio"
                f" (theta {name})",
                paper_text="slope 2",
                paper_values=(2.0,),
                labels=("X", "Y", "Z"),
                tolerance=Tolerance("relative", 0.10),
                values=lambda t, theta=theta: _slopes(t["scaling_law"], theta),
                note="log-log slope of eq. (20) against r over 29.6-60 mm",
            )
            for name, theta in (("~ 0", 0.0), ("= pi/18", 10.0), ("= pi/12", 15.0))
        ),
        _Spec(
            studies=("load_test",),
            source="Sec. V.B, Fig. 17",
            claim="the horizontal arm holds 200 g at r = 32 mm, 500 g at 46 mm, 1000 g at 58 mm",
            paper_text="held",
            labels=cases,
            unit="mm",
            tolerance=Tolerance("at most", 1.0, "mm"),
            values=lambda t: [
                abs(_load_case(t, r, m).column("end_z_mm")[-1]) for r, m in LOAD_TEST_CASES
            ],
            note=lambda t: (
                "|end z| settled, the end held on the horizontal axis by the end-position"
                " controller; settled after "
                + ", ".join(
                    f"{_load_case(t, r, m).column('time_s')[-1]:.1f}" for r, m in LOAD_TEST_CASES
                )
                + f" s (each phase may take the screw's travel plus {CONTROLLED_SETTLE_S:g} s)"
            ),
        ),
        _Spec(
            studies=("load_test",),
            source="Sec. V.B",
            claim="as the load increases (200 to 1000 g) the end moves up by 5 mm",
            paper_text="5 mm",
            paper_values=(5.0,),
            labels=("rise of end z",),
            unit="mm",
            tolerance=Tolerance("absolute", 2.5, "mm"),
            values=lambda t: [
                _load_case(t, *heavy).column("end_z_mm")[-1]
                - _load_case(t, *light).column("end_z_mm")[-1]
            ],
            note="the end-position controller holds z = 0 in every phase, so the end does not"
            " rise; the paper adjusted the cable forces by hand",
        ),
        _Spec(
            studies=("load_test",),
            source="Sec. V.B",
            claim="the motors' peak current rises from 109 mA to 175 mA",
            paper_text="109; 175 mA",
            paper_values=tuple(a * A_TO_MA for a in PAPER_PEAK_CURRENTS_A),
            labels=(cases[0], cases[-1]),
            unit="mA",
            tolerance=Tolerance("relative", 0.25),
            values=lambda t: [
                _peak_current_mA(_load_case(t, *c), num_cables) for c in (light, heavy)
            ],
            note=lambda t: (
                "x"
                + " and x".join(
                    f"{_peak_current_mA(_load_case(t, *c), num_cables) / (p * A_TO_MA):.1f}"
                    for c, p in zip((light, heavy), PAPER_PEAK_CURRENTS_A, strict=True)
                )
                + " the paper's (settled: x"
                + " and x".join(
                    f"{_settled_current_mA(_load_case(t, *c), num_cables) / (p * A_TO_MA):.1f}"
                    for c, p in zip((light, heavy), PAPER_PEAK_CURRENTS_A, strict=True)
                )
                + "); the paper gives no tensions, spool radius or pre-tension"
            ),
        ),
        _Spec(
            studies=("load_test",),
            source="Sec. V.B",
            claim="the same, as the ratio heaviest / lightest",
            paper_text=f"{PAPER_PEAK_CURRENTS_A[1] / PAPER_PEAK_CURRENTS_A[0]:.2f}",
            paper_values=(PAPER_PEAK_CURRENTS_A[1] / PAPER_PEAK_CURRENTS_A[0],),
            labels=("peak ratio",),
            tolerance=Tolerance("relative", 0.10),
            values=lambda t: [
                _peak_current_mA(_load_case(t, *heavy), num_cables)
                / _peak_current_mA(_load_case(t, *light), num_cables)
            ],
        ),
        _Spec(
            studies=("stiffness_measurement",),
            source="Sec. V.B, Figs. 18-19",
            claim="eq. (20) agrees with the stiffness measured by eq. (23) (the paper's"
            " protocol: no load, then 200 g)",
            paper_text="agrees (ratio 1)",
            paper_values=(1.0,),
            labels=radii3,
            tolerance=Tolerance("relative", 0.10),
            values=lambda t: (
                t["stiffness_measurement"].column("eq20_N_per_m")
                / t["stiffness_measurement"].column("paper_protocol_secant_N_per_m")
            ),
            note="eq. (20) / K_p; eq. (20) counts the cables that the load slackens and drops"
            " the Hessian terms of gravity and tension",
        ),
        _Spec(
            studies=("stiffness_measurement",),
            source="Sec. V.B, Figs. 18-19",
            claim="the same, with K_p = dF/dz at 200 g (central difference)",
            paper_text="agrees (ratio 1)",
            paper_values=(1.0,),
            labels=radii3,
            tolerance=Tolerance("relative", 0.10),
            values=lambda t: (
                t["stiffness_measurement"].column("eq20_N_per_m")
                / t["stiffness_measurement"].column("simulated_Kp_N_per_m")
            ),
            note="eq. (20) / K_p",
        ),
        _Spec(
            studies=("stiffness_measurement",),
            source="Sec. III.C, V.B",
            claim="the stiffness model predicts the measured stiffness: eq. (19) of the held arm",
            paper_text="agrees (ratio 1)",
            paper_values=(1.0,),
            labels=radii3,
            tolerance=Tolerance("relative", 0.10),
            values=lambda t: (
                t["stiffness_measurement"].column("eq19_held_N_per_m")
                / t["stiffness_measurement"].column("simulated_Kp_N_per_m")
            ),
            note="eq. (19) / K_p (dF/dz); taut cables, the Hessian terms of the settled"
            " tensions and gravity",
        ),
        _Spec(
            studies=("stiffness_measurement",),
            source="Sec. V.B, Fig. 19",
            claim="the theoretical and measured stiffness and their error at r = 30, 40, 50 mm",
            paper_text="drawn in Fig. 19 only",
            labels=radii3,
            unit="N/m",
            values=lambda t: t["stiffness_measurement"].column("paper_protocol_secant_N_per_m"),
            note="this run: K_p by the paper's protocol",
        ),
        _Spec(
            studies=("stiffness_measurement",),
            source="Abstract; Sec. VI",
            claim="in the experiments the stiffness varies by about 400 %",
            paper_text="ratio 4",
            paper_values=(4.0,),
            labels=("paper's protocol", "dF/dz"),
            tolerance=Tolerance("relative", 0.10),
            values=lambda t: [
                (k := t["stiffness_measurement"].column(c))[-1] / k[0]
                for c in ("paper_protocol_secant_N_per_m", "simulated_Kp_N_per_m")
            ],
            note="K_p at 50 mm / K_p at 30 mm, the paper's measured radii",
        ),
        _Spec(
            studies=("diameter_change",),
            source="Sec. II, V.B",
            claim="the radius changes continuously while the arm is held under load",
            paper_text="changes",
            labels=(f"|r - {END_RADIUS_M * M_TO_MM:.0f} mm| at the end",),
            unit="mm",
            tolerance=Tolerance("at most", 0.1, "mm"),
            values=lambda t: [_diameter_change(t)[3]],
            note="30 to 60 mm with 200 g hung at the end",
        ),
        _Spec(
            studies=("diameter_change",),
            source="Sec. V.B",
            claim="how long a diameter change takes under load, and how the end moves",
            paper_text="not given",
            labels=("time to 60 mm [s]", "end z before [mm]", "end z after [mm]"),
            values=lambda t: _diameter_change(t)[:3],
            note="this run: 30 to 60 mm with 200 g, the screw motor at its rated speed",
        ),
        _Spec(
            studies=("apertures",),
            source="Sec. V.C, Fig. 20",
            claim="the radius set to 55 mm passes the 70 mm ring",
            paper_text="55 mm",
            paper_values=(55.0,),
            labels=(rings[0],),
            unit="mm",
            tolerance=Tolerance("absolute", 1.0, "mm"),
            values=lambda t: [_at_ring(t, 0)],
            note=ring_note(0),
        ),
        _Spec(
            studies=("apertures",),
            source="Sec. V.C, Fig. 20",
            claim="the radius set to 35 mm passes the 40 mm ring",
            paper_text="35 mm",
            paper_values=(35.0,),
            labels=(rings[1],),
            unit="mm",
            tolerance=Tolerance("absolute", 1.0, "mm"),
            values=lambda t: [_at_ring(t, 1)],
            note=ring_note(1),
        ),
        _Spec(
            studies=("grasp",),
            source="Sec. V.C, Fig. 21",
            claim="widened to the cup's 32 mm, the arm holds the cup by friction",
            paper_text="holds",
            labels=(f"screw motor current, {GRASP_CUP_MASS_G:.0f} g cup",),
            unit="mA",
            tolerance=Tolerance("at most", limit_mA, "mA (the drives' limit)"),
            values=lambda t: [_grasp(t, "motor_current_mA")],
            note=lambda t: (
                f"radial force {_grasp(t, 'radial_force_N'):.2f} N; the cup's mass"
                f" ({GRASP_CUP_MASS_G:.0f} g) and the friction ({DEFAULT_FRICTION:g}) are"
                " assumed, the paper gives neither"
            ),
        ),
    ]
