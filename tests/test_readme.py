"""The README's and the guides' commands run as written (issue 11).

Every line of every fenced ``bash`` block in ``README.md`` and ``docs/*.md`` is accounted
for: it is run, or it is listed in ``NOT_RUN`` with the reason. A block's lines run one
after another, through ``bash``, in a fresh folder that holds a copy of the repository's
``examples/`` (as a clone's root does), so that a command may use what an earlier line of
its block wrote (``vdscsm replay runs/r1/frames.asc`` after the lab run). ``vdscsm`` there
is this interpreter's ``python -m vdscsm_drake``. Each command must exit 0, or the code its
comment names as ``(exits N)``.

Two kinds of line are not run verbatim, and the test says so in its output:

- The install line ``python3 -m venv ... && pip install . && vdscsm reproduce``: only its
  last command, ``vdscsm reproduce``, runs, in this test's environment (``.ci/run`` does
  the install in a fresh virtual environment).
- ``vdscsm lab`` commands. A lab command without ``--dry-run`` is for the real prototype
  (``examples/lab.yaml`` names the SocketCAN bus ``can0``), which CI does not have: the
  test appends ``--set 'hardware.bus=!SimulatedDrivers {}'``, the simulated drivers of
  ``--dry-run``. Every lab command also gets the largest real-time bounds the parameters
  allow (``hardware.deadline_s`` and ``hardware.feedback_timeout_s`` 1 s, appended as
  ``--set``): a shared CI machine is no real-time host, and a ``--paced`` dry run runs on
  its wall clock (a lockstep one, the default, ignores them). On a loaded 2-core VM a
  wall-clock dry run latched "the control cycle ran ... late" with the prototype's 50 ms,
  and once with 0.5 s (677 ms late). The test checks the command lines, scenarios and logs, not
  the machine's scheduling; the fault checks are tested in ``tests/test_fault_matrix.py``.

``console`` blocks are not run: ``docs/performance.md`` keeps the benchmark runs there
(6 minutes for the full run; ``tests/test_benchmarks.py`` runs every suite ``--quick``).
Inline code spans are not run either. Blocks with a long command (``reproduce``, ``lab``)
are marked ``slow``.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import stat
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from analysis.reproduce import study_keys
from tests.claims_table import check_claims_table
from vdscsm_drake.params import load_params

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
EXAMPLES = ROOT / "examples"

# The install line: run only its last command (the install is .ci/run's).
INSTALL_LINE = "python3 -m venv .venv && . .venv/bin/activate && pip install . && vdscsm reproduce"
RUN_INSTEAD = {INSTALL_LINE: "vdscsm reproduce"}
# Lines of bash blocks that are not run, and why.
NOT_RUN = {
    "pip install -e '.[test]' && python -m pytest -q": "the test command itself (.ci/run runs it)",
    "VDSCSM_CAN_INTERFACE=socketcan VDSCSM_CAN_CHANNEL=can0 python -m pytest -q"
    " tests/test_rmds_drivers.py tests/test_hardware_station.py": "needs the prototype on can0",
}
# For vdscsm lab: the simulated drivers in place of the prototype's bus, and the largest
# real-time bounds, for a machine that is not a real-time host.
SIMULATED_BUS = "--set 'hardware.bus=!SimulatedDrivers {}'"
RELAXED_TIMING = "--set hardware.deadline_s=1 --set hardware.feedback_timeout_s=1"
SLOW_COMMANDS = ("vdscsm reproduce", "vdscsm lab")
TIMEOUT_S = 600


@dataclass(frozen=True)
class Command:
    line: str  # as written
    run: str  # what runs
    expected_code: int


@dataclass(frozen=True)
class Block:
    document: Path
    line_number: int  # of the opening fence
    commands: tuple[Command, ...]

    @property
    def name(self) -> str:
        return f"{self.document.relative_to(ROOT)}:{self.line_number}"


def fenced_blocks(text: str) -> list[tuple[str, int, list[str]]]:
    """(language, line number of the opening fence, lines) of every fenced block."""
    blocks: list[tuple[str, int, list[str]]] = []
    current: tuple[str, int, list[str]] | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        fence = re.match(r"^\s*```(\S*)\s*$", line)
        if current is None and fence:
            current = (fence.group(1), number, [])
        elif current is not None and re.match(r"^\s*```\s*$", line):
            blocks.append(current)
            current = None
        elif current is not None:
            current[2].append(line)
    assert current is None, f"unclosed fence at line {current[1]}"
    return blocks


def command_for(line: str) -> Command:
    run = RUN_INSTEAD.get(line, line)
    assert run.startswith("vdscsm "), (
        f"a bash line that the test neither runs nor lists in NOT_RUN: {line!r}"
    )
    expected = re.search(r"\(exits (\d+)\)", line)
    words = shlex.split(run, comments=True)
    if words[1] == "lab":
        command = shlex.join(words)
        if "--dry-run" not in words:
            command += " " + SIMULATED_BUS
        run = command + " " + RELAXED_TIMING
    return Command(line=line, run=run, expected_code=int(expected.group(1)) if expected else 0)


def bash_blocks() -> list[Block]:
    blocks = []
    for document in DOCUMENTS:
        for language, number, lines in fenced_blocks(document.read_text(encoding="utf-8")):
            if language != "bash":
                continue
            commands = tuple(
                command_for(line.strip())
                for line in lines
                if line.strip()
                and not line.lstrip().startswith("#")
                and line.strip() not in NOT_RUN
            )
            if commands:
                blocks.append(Block(document=document, line_number=number, commands=commands))
    return blocks


BLOCKS = bash_blocks()


def _param(block: Block):
    slow = any(c.run.startswith(SLOW_COMMANDS) for c in block.commands)
    return pytest.param(block, id=block.name, marks=[pytest.mark.slow] if slow else [])


@pytest.fixture
def clone_root(tmp_path: Path) -> Path:
    """A fresh folder with the repository's examples/ and ``vdscsm`` on PATH."""
    root = tmp_path / "clone"
    shutil.copytree(EXAMPLES, root / "examples")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    script = bin_dir / "vdscsm"
    script.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m vdscsm_drake "$@"\n')
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    return root


@pytest.mark.parametrize("block", [_param(b) for b in BLOCKS])
def test_bash_block_runs_as_written(block: Block, clone_root: Path) -> None:
    env = dict(os.environ)
    env["PATH"] = f"{clone_root.parent / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    for command in block.commands:
        if command.run != command.line:
            print(f"{block.name}: {command.line!r} runs as {command.run!r}")
        done = subprocess.run(
            ["bash", "-c", command.run],
            cwd=clone_root,
            env=env,
            stdin=subprocess.DEVNULL,  # simulate --meshcat waits for Enter on a terminal
            capture_output=True,
            text=True,
            timeout=TIMEOUT_S,
            check=False,
        )
        assert done.returncode == command.expected_code, (
            f"{block.name}: {command.run!r} exited {done.returncode}, expected"
            f" {command.expected_code}\n--- stdout\n{done.stdout[-3000:]}\n"
            f"--- stderr\n{done.stderr[-3000:]}"
        )
        if command.run == "vdscsm reproduce":
            _check_the_readmes_promise(clone_root / "reproduce")


def _check_the_readmes_promise(out: Path) -> None:
    """What the README says its first command writes: a CSV and a PNG per figure, every
    study run, and report.md opening with the claims table, each claim with its values."""
    report = (out / "report.md").read_text(encoding="utf-8")
    figures = sorted(out.glob("*.png"))
    assert len(figures) == len(study_keys())
    for figure in figures:
        assert figure.stat().st_size > 0 and figure.with_suffix(".csv").stat().st_size > 0
        assert f"]({figure.name})" in report, f"report.md shows no {figure.name}"
    claims = check_claims_table(out)
    assert all(c["verdict"] != "not run" and "could not read" not in c["note"] for c in claims)
    assert (out / "params.yaml").exists()


def test_every_bash_line_is_run_or_listed() -> None:
    """The NOT_RUN and RUN_INSTEAD entries are still in the documents (not stale)."""
    lines = {
        line.strip()
        for document in DOCUMENTS
        for language, _, block in fenced_blocks(document.read_text(encoding="utf-8"))
        if language == "bash"
        for line in block
    }
    for listed in [*NOT_RUN, *RUN_INSTEAD]:
        assert listed in lines, f"listed but in no bash block: {listed!r}"
    assert sum(len(b.commands) for b in BLOCKS) >= 20


def test_readme_starts_with_the_two_commands() -> None:
    """.ci/run runs the second one verbatim."""
    start = "# vdscsm-drake\n\n```bash\n" + INSTALL_LINE + "\n```\n```bash\n"
    start += "pip install -e '.[test]' && python -m pytest -q\n```\n"
    assert (ROOT / "README.md").read_text(encoding="utf-8").startswith(start)
    assert "pip install -e '.[test]' && python -m pytest -q" in (ROOT / ".ci" / "run").read_text()


def test_every_example_loads_and_is_used() -> None:
    text = "\n".join(document.read_text(encoding="utf-8") for document in DOCUMENTS)
    examples = sorted(EXAMPLES.glob("*.yaml"))
    assert examples
    for example in examples:
        params = load_params(scenario_file=example)
        assert f"examples/{example.name}" in text, f"{example.name} is used by no guide"
        if example.name == "lab.yaml":  # for the real prototype: its bus is a real CAN bus
            assert type(params.hardware.bus).__name__ == "CanDriver"
            assert params.hardware.bus.interface == "socketcan"
    for named in re.findall(r"--scenario\s+(\S+\.yaml)", text):
        written_before = re.search(rf">\s*{re.escape(named)}", text) or named in (
            f"{folder}/calibrated.yaml" for folder in re.findall(r"vdscsm calibrate\s+(\S+)", text)
        )
        assert named.startswith("examples/") or written_before, f"{named} does not ship"
        assert not named.startswith("examples/") or (ROOT / named).is_file(), named


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(document: Path) -> set[str]:
    text, anchors, fenced = document.read_text(encoding="utf-8"), set(), False
    for line in text.splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
        elif not fenced and (heading := re.match(r"^#{1,6}\s+(.*)$", line)):
            anchors.add(_slug(heading.group(1)))
    return anchors


def test_relative_links_and_anchors_resolve() -> None:
    for document in [*DOCUMENTS]:
        text = document.read_text(encoding="utf-8")
        text = re.sub(r"```.*?```", "", text, flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"^[a-z]+://", target):
                continue
            path, _, anchor = target.partition("#")
            resolved = (document.parent / path).resolve() if path else document
            assert resolved.exists(), f"{document.name}: {target} does not exist"
            if anchor:
                assert anchor in _anchors(resolved), f"{document.name}: no anchor {target}"
