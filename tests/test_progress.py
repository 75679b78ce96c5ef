"""Progress on standard error: one line per stage of the solve unless ``--quiet``; IPOPT's
own log only with ``--verbose``.

Would catch a reporter that is never handed to the driver (no lines), one that ignores
``--quiet``, progress written to standard output (where the summary line goes), and
IPOPT's log leaking without ``--verbose``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from planner.cli import main
from planner.progress import ProgressReporter

ROOT = Path(__file__).resolve().parents[1]
FLAT = ROOT / "routes" / "flat_track.toml"
COARSE = ["--set", "route.step_m=1000", "--no-plot"]


def progress_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("planner: [")]


def test_solve_prints_one_line_per_stage(tmp_path, capsys):
    """A solve's stages in order on standard error: the first guess, the first mesh, the
    refinement rounds, each with the elapsed time and (but the guess) the arrival."""
    assert main(["solve", str(FLAT), "--out", str(tmp_path / "out"), *COARSE]) == 0
    captured = capsys.readouterr()
    lines = progress_lines(captured.err)
    assert lines, captured.err
    assert "first guess" in lines[0]
    assert "first mesh" in lines[1] and "arrival" in lines[1] and " h" in lines[1]
    assert all(" s] " in line for line in lines)
    assert any("mesh round 1" in line for line in lines[2:])
    assert not progress_lines(captured.out)
    assert "optimal:" in captured.out


def test_quiet_silences_the_progress(tmp_path, capsys):
    assert main(["solve", str(FLAT), "--out", str(tmp_path / "out"), "--quiet", *COARSE]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip() == ""
    assert "optimal:" in captured.out


def test_ipopt_log_only_with_verbose(tmp_path):
    """IPOPT writes its log on the process's own standard output, so this runs the command."""
    environment = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), MPLBACKEND="Agg")
    runs = {}
    for flag in ("--quiet", "--verbose"):
        runs[flag] = subprocess.run(
            [sys.executable, "-m", "planner", "solve", str(FLAT), "--out", str(tmp_path / flag.strip("-")), flag, *COARSE],
            cwd=ROOT, env=environment, capture_output=True, text=True, timeout=300,
        )
        assert runs[flag].returncode == 0, runs[flag].stderr
    assert "EXIT:" not in runs["--quiet"].stdout and "EXIT:" in runs["--verbose"].stdout
    assert progress_lines(runs["--verbose"].stderr)


def test_reporter_line_format():
    """The reporter's lines: elapsed seconds from its clock, the stage and the arrival in hours."""
    import io

    ticks = iter([0.0, 2.5, 7.25])
    stream = io.StringIO()
    reporter = ProgressReporter(stream, clock=lambda: next(ticks))
    reporter("guess", name="cruise", ordering=None)
    reporter("mesh round", round=2, nodes=1200, arrival_s=7200.0, status="optimal", deviation=3e-4)
    assert stream.getvalue().splitlines() == [
        "planner: [   2.5 s] first guess: cruise",
        "planner: [   7.2 s] mesh round 2: 1200 nodes, arrival 2.0000 h; re-simulation within 3.0e-04; optimal",
    ]
