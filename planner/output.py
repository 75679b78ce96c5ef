"""The output folder: checked before the solve, written as one whole set of files.

A folder the planner writes holds the files of one run or none of them:

* :func:`check_output_folder` runs before the solve and refuses (exit 2) an ``--out``
  that names a file, that cannot be created or written, or where a plan file's name is
  taken by a folder; so a long solve never ends in an unwritable folder.
* :func:`write_output_set` writes every file of a run whole into a staging folder beside
  the target and then puts that folder in the target's place in one step (an atomic
  exchange of the two folders where the system has one, else two renames between which
  the target does not exist at all).  A folder that also holds files that are not the
  planner's (say ``--out .``) is never replaced: the run's files are staged inside it,
  the earlier run's files that this run does not write are removed, and the new files
  are renamed into place, ``summary.json`` last.  Either way no file of an earlier run
  stays beside the new ones, and a failure (a full disk, Ctrl-C) removes everything
  staged and leaves the folder as it was.
* Files and folders are created with the modes the umask allows (``0666 & ~umask`` and
  ``0777 & ~umask``), as any tool's.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import os
import secrets
import shutil
import stat
from dataclasses import dataclass, field
from pathlib import Path

from .errors import InputError, OutputError

#: Every file a plan may write; a folder holding only these (and staging leftovers) is
#: an earlier run's and may be replaced whole.
PLAN_FILE_NAMES = ("profile.csv", "summary.json", "sheet.csv", "profile.png", "days.png", "map.png", "compare.csv", "compare.png")
#: Prefix of the staging folders (beside the target, or inside it).
STAGING_PREFIX = ".planner-partial-"


@dataclass
class WrittenSet:
    """What :func:`write_output_set` did.

    Attributes
    ----------
    folder : the output folder
    files : the files written, in the folder
    replaced : names of an earlier run's files that were replaced or removed
    """

    folder: Path
    files: list[Path] = field(default_factory=list)
    replaced: list[str] = field(default_factory=list)


def _umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _reason(error: OSError) -> str:
    return error.strerror or str(error)


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists."""
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(path.anchor or ".")


def check_output_folder(out) -> None:
    """Refuse an output folder that the plan could not be written to, before any solve.

    Parameters
    ----------
    out : str or Path
        The folder ``--out`` names; created later if it does not exist.

    Raises
    ------
    InputError
        One sentence naming the folder and what is wrong: it is a file, it cannot be
        created or written, or a plan file's name is a folder in it.
    """
    folder = Path(os.path.abspath(out))
    label = str(out)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{label}: --out names a file, not a folder; give a folder for the plan's files.")
    if folder.is_dir():
        for name in PLAN_FILE_NAMES:
            inside = folder / name
            if os.path.lexists(inside) and (inside.is_dir() or not (inside.is_file() or inside.is_symlink())):
                raise InputError(
                    f"{inside}: is a folder (or not a regular file), so the plan's {name} cannot be "
                    "written there; remove it or give another --out."
                )
        _probe_writable(folder, label)
        return
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        raise InputError(f"{label}: cannot be created, because {existing} is a file and not a folder.")
    _probe_writable(existing, label, creating=True)


def _probe_writable(folder: Path, label: str, creating: bool = False) -> None:
    """Create and remove a folder in ``folder``: proof that the run can write there."""
    probe = folder / f"{STAGING_PREFIX}probe-{secrets.token_hex(4)}"
    try:
        os.mkdir(probe)
        os.rmdir(probe)
    except OSError as error:
        what = f"cannot be created in {folder}" if creating else "cannot be written"
        raise InputError(f"{label}: the output folder {what} ({_reason(error)}); give a folder you can write to.") from None


# --------------------------------------------------------------------------------------
# Writing a whole set
# --------------------------------------------------------------------------------------
def write_output_set(out, contents: dict[str, bytes], last: str = "summary.json") -> WrittenSet:
    """Write ``contents`` (file name -> bytes) as the whole content of the plan folder ``out``.

    Parameters
    ----------
    out : str or Path
        The output folder, created if needed.
    contents : dict of str to bytes
        Every file of the run by name (names from :data:`PLAN_FILE_NAMES`).
    last : str
        The file put in place last where files are renamed one by one, so that its
        presence means the set is complete.

    Returns
    -------
    WrittenSet

    Raises
    ------
    InputError
        The folder is not usable (as :func:`check_output_folder`).
    OutputError
        A write failed (a full disk, say): one sentence; nothing of this run is left
        behind and the folder holds what it held before.
    """
    check_output_folder(out)
    folder = Path(os.path.abspath(out))
    masks = _umask()
    file_mode, folder_mode = 0o666 & ~masks, 0o777 & ~masks
    if folder.is_dir() and not _replaceable_whole(folder):
        return _write_inside(folder, out, contents, last, file_mode)
    staging = folder.parent / f"{STAGING_PREFIX}{folder.name}-{secrets.token_hex(4)}"
    try:
        os.makedirs(folder.parent, exist_ok=True)
        os.mkdir(staging, folder_mode)
    except OSError as error:
        # the parent is not writable (the folder itself is): stage inside it instead
        if folder.is_dir():
            return _write_inside(folder, out, contents, last, file_mode)
        raise OutputError(f"{out}: the output folder could not be created ({_reason(error)}); nothing was written.") from None
    try:
        _write_files(staging, contents, file_mode)
        replaced = _swap_in(staging, folder)
    except BaseException as error:
        shutil.rmtree(staging, ignore_errors=True)
        if isinstance(error, OSError):
            raise OutputError(f"{out}: the plan could not be written ({_reason(error)}); nothing was written.") from None
        raise
    return WrittenSet(folder, [folder / name for name in contents], replaced)


def _replaceable_whole(folder: Path) -> bool:
    """True where ``folder`` holds nothing but an earlier run's files and may be replaced.

    A symbolic link, a mount point and the working folder (or one above it) are kept
    as they are, and so is a folder with any other file.
    """
    if folder.is_symlink() or os.path.ismount(folder):
        return False
    here = Path(os.getcwd())
    if here == folder or folder in here.parents:
        return False
    for entry in os.scandir(folder):
        if entry.name in PLAN_FILE_NAMES and entry.is_file(follow_symlinks=False):
            continue
        if entry.name.startswith(STAGING_PREFIX):
            continue
        return False
    return True


def _write_files(folder: Path, contents: dict[str, bytes], file_mode: int) -> None:
    """Each file written whole and flushed to the disk, so that a full disk shows here."""
    for name, data in contents.items():
        handle = os.open(folder / name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, file_mode)
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(first: Path, second: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where the system cannot."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    result = renameat2(_AT_FDCWD, os.fsencode(first), _AT_FDCWD, os.fsencode(second), _RENAME_EXCHANGE)
    if result == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP, errno.EXDEV):
        return False
    raise OSError(code, os.strerror(code), str(second))


def _swap_in(staging: Path, folder: Path) -> list[str]:
    """Put ``staging`` in the place of ``folder``; returns the earlier run's file names."""
    if not folder.exists():
        os.rename(staging, folder)
        return []
    earlier = sorted(name for name in os.listdir(folder) if name in PLAN_FILE_NAMES)
    os.chmod(staging, stat.S_IMODE(os.stat(folder).st_mode))  # the folder keeps its mode
    if _exchange(staging, folder):
        shutil.rmtree(staging, ignore_errors=True)  # now the earlier run's folder
        return earlier
    aside = folder.parent / f"{STAGING_PREFIX}{folder.name}-earlier-{secrets.token_hex(4)}"
    os.rename(folder, aside)
    try:
        os.rename(staging, folder)
    except BaseException:
        os.rename(aside, folder)
        raise
    shutil.rmtree(aside, ignore_errors=True)
    return earlier


def _write_inside(folder: Path, out, contents: dict[str, bytes], last: str, file_mode: int) -> WrittenSet:
    """Stage the files inside ``folder`` (it holds other files), then rename them in."""
    staging = folder / f"{STAGING_PREFIX}{secrets.token_hex(4)}"
    try:
        os.mkdir(staging, 0o700)
        _write_files(staging, contents, file_mode)
    except BaseException as error:
        shutil.rmtree(staging, ignore_errors=True)
        if isinstance(error, OSError):
            raise OutputError(f"{out}: the plan could not be written ({_reason(error)}); nothing was written.") from None
        raise
    earlier = sorted(name for name in PLAN_FILE_NAMES if os.path.lexists(folder / name))
    order = [name for name in contents if name != last] + ([last] if last in contents else [])
    try:
        # first the earlier run's files that this run does not write, and its summary:
        # while the new files go in, no summary describes a mixture
        for name in earlier:
            if name not in contents or name == last:
                os.unlink(folder / name)
        for name in order:
            os.replace(staging / name, folder / name)
    except OSError as error:
        raise OutputError(
            f"{out}: the plan's files could not be put in place ({_reason(error)}); the folder may hold part of this run "
            f"without its {last}."
        ) from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return WrittenSet(folder, [folder / name for name in contents], earlier)
