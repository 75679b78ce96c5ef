"""The output side: the folder checked before the solve, whole sets of files, the umask,
full disks, and numbers printed for people.

Most tests call :mod:`planner.output` directly with small byte contents (no solve);
the command-line tests that need a plan solve the built-in flat track once (about a
second).  A real full filesystem is a 64 kB tmpfs, mounted where the machine allows it
(root, Linux); elsewhere those tests skip and the monkeypatched ENOSPC tests remain.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import stat
import subprocess
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from test_cli import FLAT, assert_one_clean_error_line, run_planner

from planner import output
from planner.errors import InputError, OutputError
from planner.output import check_output_folder, write_output_set
from planner.text import fixed, readable

#: A negative number in text (not a hyphen inside a word or a date).
NEGATIVE_NUMBER = re.compile(r"(?<![\w.:-])-\d+(?:\.\d+)?(?:e[-+]?\d+)?")
#: A run's files as small stand-ins.
RUN_A = {"profile.csv": b"a,b\n1,2\n", "profile.png": b"\x89PNG A", "summary.json": b'{"run": "A"}\n'}
RUN_B = {"profile.csv": b"a,b\n3,4\n", "summary.json": b'{"run": "B"}\n'}


def contents_of(folder: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in folder.iterdir()}


def leftovers(*folders: Path) -> list[str]:
    """Staging folders left in any of ``folders``."""
    return [entry.name for folder in folders if folder.is_dir() for entry in folder.iterdir()
            if entry.name.startswith(output.STAGING_PREFIX)]


@contextlib.contextmanager
def umask(mask: int):
    previous = os.umask(mask)
    try:
        yield
    finally:
        os.umask(previous)


@contextlib.contextmanager
def tmpfs(folder: Path, *options: str):
    """A small tmpfs mounted on ``folder``; skips the test where mounting is not allowed."""
    folder.mkdir(parents=True, exist_ok=True)
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", ",".join(options), "tmpfs", str(folder)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({mounted.stderr.strip() or 'mount failed'})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], capture_output=True)


# --------------------------------------------------------------------------------------
# The folder checked before the solve
# --------------------------------------------------------------------------------------
def test_an_out_that_is_a_file_is_refused(tmp_path: Path):
    target = tmp_path / "plan.txt"
    target.write_text("not a folder")
    with pytest.raises(InputError, match=r"plan\.txt: --out names a file, not a folder; give a folder"):
        check_output_folder(target)
    with pytest.raises(InputError, match=r"cannot be created, because .*plan\.txt is a file and not a folder\.$"):
        check_output_folder(target / "inside")


def test_a_folder_that_cannot_be_created_is_refused():
    with pytest.raises(InputError, match=r"^/proc/x/plan: the output folder cannot be created in /proc "):
        check_output_folder("/proc/x/plan")


def test_a_plan_file_name_taken_by_a_folder_is_refused(tmp_path: Path):
    (tmp_path / "profile.csv").mkdir()
    with pytest.raises(InputError, match=r"profile\.csv: is a folder \(or not a regular file\), so the plan's "):
        check_output_folder(tmp_path)


def test_a_folder_that_cannot_be_written_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    def refuse(path, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(path))

    monkeypatch.setattr(output.os, "mkdir", refuse)
    with pytest.raises(InputError, match=r": the output folder cannot be written \(Permission denied\); give a folder"):
        check_output_folder(tmp_path)


def test_a_read_only_filesystem_is_refused(tmp_path: Path):
    with tmpfs(tmp_path / "ro", "ro", "size=64k") as folder:
        with pytest.raises(InputError, match=r"cannot be written \(Read-only file system\)"):
            check_output_folder(folder)
        with pytest.raises(InputError, match=r"cannot be created in .* \(Read-only file system\)"):
            check_output_folder(folder / "new")


@pytest.mark.parametrize("make_out", [
    lambda tmp: (tmp / "file.txt").write_text("x") and tmp / "file.txt",
    lambda tmp: Path("/proc/x"),
    lambda tmp: (tmp / "out" / "profile.csv").mkdir(parents=True) or tmp / "out",
], ids=["existing file", "/proc/x", "profile.csv a folder"])
def test_solve_into_an_unusable_out_exits_2_before_the_solve(tmp_path: Path, make_out):
    out = make_out(tmp_path)
    clock = time.perf_counter()
    result = run_planner("solve", FLAT, "--out", out)
    line = assert_one_clean_error_line(result)
    assert result.returncode == 2
    assert line.startswith(f"planner: {out}")
    assert "planning" not in result.stdout and "optimal" not in result.stdout, "the solve started"
    assert time.perf_counter() - clock < 30.0


# --------------------------------------------------------------------------------------
# Whole sets, the umask
# --------------------------------------------------------------------------------------
def test_a_new_folder_holds_exactly_the_run_s_files(tmp_path: Path):
    out = tmp_path / "deep" / "plan"
    written = write_output_set(out, RUN_A)
    assert contents_of(out) == RUN_A
    assert sorted(p.name for p in written.files) == sorted(RUN_A) and written.replaced == []
    assert leftovers(tmp_path / "deep", out) == []


def test_an_earlier_run_is_replaced_whole(tmp_path: Path):
    out = tmp_path / "plan"
    write_output_set(out, RUN_A)
    written = write_output_set(out, RUN_B)
    assert contents_of(out) == RUN_B, "the earlier run's profile.png must go"
    assert written.replaced == ["profile.csv", "profile.png", "summary.json"]
    assert leftovers(tmp_path, out) == []


def test_the_replacement_works_without_an_atomic_exchange(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(output, "_exchange", lambda first, second: False)
    out = tmp_path / "plan"
    write_output_set(out, RUN_A)
    write_output_set(out, RUN_B)
    assert contents_of(out) == RUN_B and leftovers(tmp_path, out) == []


def test_a_folder_with_other_files_keeps_them_and_loses_the_stale_plan_files(tmp_path: Path):
    out = tmp_path / "notes"
    out.mkdir()
    (out / "my_notes.txt").write_text("keep me")
    write_output_set(out, RUN_A)
    written = write_output_set(out, RUN_B)
    assert contents_of(out) == {**RUN_B, "my_notes.txt": b"keep me"}
    assert "profile.png" in written.replaced
    assert leftovers(out) == []


def test_files_and_folders_follow_the_umask(tmp_path: Path):
    with umask(0o027):
        write_output_set(tmp_path / "plan", RUN_A)
    assert stat.S_IMODE((tmp_path / "plan").stat().st_mode) == 0o750
    for name in RUN_A:
        assert stat.S_IMODE((tmp_path / "plan" / name).stat().st_mode) == 0o640
    with umask(0o002):
        write_output_set(tmp_path / "plan", RUN_B)
    assert stat.S_IMODE((tmp_path / "plan" / "profile.csv").stat().st_mode) == 0o664
    assert stat.S_IMODE((tmp_path / "plan").stat().st_mode) == 0o750, "a replaced folder keeps its mode"


# --------------------------------------------------------------------------------------
# Write failures leave nothing behind
# --------------------------------------------------------------------------------------
def failing_fsync(after: int):
    """An os.fsync that reports a full disk from its ``after``-th call on."""
    calls = {"n": 0}
    real = os.fsync

    def fsync(handle):
        calls["n"] += 1
        if calls["n"] > after:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(handle)

    return fsync


@pytest.mark.parametrize("other_files", [False, True], ids=["plan folder", "folder with other files"])
def test_a_full_disk_leaves_the_folder_as_it_was(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, other_files):
    out = tmp_path / "plan"
    out.mkdir()
    if other_files:
        (out / "my_notes.txt").write_text("keep me")
    write_output_set(out, RUN_A)
    before = contents_of(out)
    monkeypatch.setattr(output.os, "fsync", failing_fsync(after=1))
    with pytest.raises(OutputError) as caught:
        write_output_set(out, RUN_B)
    assert str(caught.value) == f"{out}: the plan could not be written (No space left on device); nothing was written."
    assert contents_of(out) == before
    assert leftovers(tmp_path, out) == []


def test_a_full_disk_on_a_new_folder_creates_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setattr(output.os, "fsync", failing_fsync(after=0))
    with pytest.raises(OutputError, match="No space left on device"):
        write_output_set(tmp_path / "plan", RUN_A)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_while_writing_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    def interrupted(handle):
        raise KeyboardInterrupt

    monkeypatch.setattr(output.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_output_set(tmp_path / "plan", RUN_A)
    assert list(tmp_path.iterdir()) == []


def test_a_really_full_filesystem(tmp_path: Path):
    with tmpfs(tmp_path / "small", "size=64k") as folder:
        write_output_set(folder / "plan", RUN_A)
        before = contents_of(folder / "plan")
        too_big = {**RUN_B, "profile.png": os.urandom(200_000)}
        with pytest.raises(OutputError, match=r"the plan could not be written \(No space left on device\); nothing was written\.$"):
            write_output_set(folder / "plan", too_big)
        assert contents_of(folder / "plan") == before
        assert leftovers(folder, folder / "plan") == []
        with pytest.raises(OutputError, match="No space left on device"):
            write_output_set(folder / "second", too_big)
        assert sorted(p.name for p in folder.iterdir()) == ["plan"]


# --------------------------------------------------------------------------------------
# The command line's files: one run, listed, readable numbers
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The flat track solved with a plot, then again into the same folder without one."""
    out = tmp_path_factory.mktemp("runs") / "out"
    first = run_planner("solve", FLAT, "--out", out, "--quiet")
    first_files = sorted(p.name for p in out.iterdir())
    second = run_planner("solve", FLAT, "--out", out, "--quiet", "--no-plot")
    return first, first_files, second, out


def test_no_plot_into_an_earlier_run_leaves_no_old_figure(two_runs):
    first, first_files, second, out = two_runs
    assert first.returncode == 0 and second.returncode == 0, second.stderr
    assert first_files == ["profile.csv", "profile.png", "sheet.csv", "summary.json"]
    assert sorted(p.name for p in out.iterdir()) == ["profile.csv", "sheet.csv", "summary.json"]
    assert "replacing an earlier run's profile.csv, profile.png, sheet.csv, summary.json" in second.stdout


def test_summary_lists_the_files_of_its_run(two_runs):
    _, _, _, out = two_runs
    summary = json.loads((out / "summary.json").read_text())
    assert summary["files"] == ["profile.csv", "sheet.csv", "summary.json"]
    assert summary["files"] == sorted(p.name for p in out.iterdir())


def test_minus_zero_is_never_printed(two_runs):
    first, _, second, out = two_runs
    # the flat track ends with the battery empty to within rounding (final SOC ~ -1e-8)
    assert json.loads((out / "summary.json").read_text())["final_soc"] == pytest.approx(0.0, abs=1e-6)
    assert "final SOC 0.000" in second.stdout
    for text in (first.stdout, second.stdout, (out / "profile.csv").read_text()):
        negatives = NEGATIVE_NUMBER.findall(text)
        assert all(float(number) != 0.0 for number in negatives), [n for n in negatives if float(n) == 0.0][:3]


def test_fixed_and_readable_numbers():
    assert fixed(-4e-9, 3) == "0.000" and fixed(-0.0, 1) == "0.0" and fixed(-0.26, 1) == "-0.3"
    assert fixed(float("nan"), 2) == "nan"
    assert readable(7719.96) == "7,720" and readable(3315.6) == "3,316" and readable(0.0321) == "0.0321"
    assert readable(1e300) == "1.000e+300" and readable(-1e-9) == "-1.000e-09" and readable(-0.0) == "0"
    assert len(readable(10.0**300)) < 12


# --------------------------------------------------------------------------------------
# Fuzzing the output side: paths, existing entries, permissions
# --------------------------------------------------------------------------------------
_FUZZ_SEGMENTS = st.sampled_from(["plan", "a b", "ü", ".hidden", "..", ".", "profile.csv", "summary.json",
                                  "x" * 200, "-dash", "new"])
_FUZZ_ENTRIES = st.lists(st.tuples(st.sampled_from(["profile.csv", "profile.png", "summary.json", "sheet.csv",
                                                    "notes.txt", ".planner-partial-old"]),
                                   st.sampled_from(["file", "folder", "link"])), max_size=4)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                 HealthCheck.too_slow])
@given(segments=st.lists(_FUZZ_SEGMENTS, min_size=1, max_size=3), entries=_FUZZ_ENTRIES,
       target_exists=st.booleans(), target_is_file=st.booleans(), mode=st.sampled_from([0o755, 0o555, 0o700]))
def test_random_output_paths_give_a_whole_set_or_one_sentence(tmp_path_factory, segments, entries, target_exists,
                                                              target_is_file, mode):
    base = tmp_path_factory.mktemp("fuzz")
    out = Path(os.path.abspath(base.joinpath(*segments)))  # ".." read lexically, as os.makedirs does
    if base != out and base not in out.parents:
        return  # outside the test's folder
    if target_exists:
        with contextlib.suppress(OSError):
            if target_is_file:
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_bytes(b"a file")
            else:
                out.mkdir(parents=True, exist_ok=True)
                for name, kind in entries:
                    entry = out / name
                    if kind == "file":
                        entry.write_bytes(b"old")
                    elif kind == "folder":
                        entry.mkdir(exist_ok=True)
                    else:
                        entry.symlink_to(base)
                os.chmod(out, mode)
    others_before = {p.name for p in out.iterdir()} - set(output.PLAN_FILE_NAMES) if out.is_dir() else set()
    try:
        check_output_folder(out)
        written = write_output_set(out, RUN_B)
    except (InputError, OutputError) as error:
        message = str(error)
        assert "\n" not in message and message.endswith(".")
        assert message.startswith(str(out)) or message.startswith(str(out.parent))
        return
    finally:
        for folder in [base, *base.rglob("*")]:
            with contextlib.suppress(OSError):
                if folder.is_dir() and not folder.is_symlink():
                    os.chmod(folder, 0o755)
    held = {p.name for p in out.iterdir() if not p.name.startswith(output.STAGING_PREFIX)}
    assert set(RUN_B) <= held
    assert not held & (set(output.PLAN_FILE_NAMES) - set(RUN_B)), "a stale plan file stayed"
    assert held - set(RUN_B) == others_before - {".planner-partial-old"} or held - set(RUN_B) <= others_before
    for name, data in RUN_B.items():
        assert (out / name).read_bytes() == data
    assert sorted(p.name for p in written.files) == sorted(RUN_B)
