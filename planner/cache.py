"""What the planner keeps on disk between runs: compiled functions and the clear sky's tables.

Both live under one folder, ``SOLAR_PLANNER_CACHE`` when set, else
``$XDG_CACHE_HOME/solar-planner`` (``~/.cache/solar-planner``).  Deleting it is always
safe: everything in it is computed again when missing, and an unreadable entry counts as
missing.  Entries are written to a temporary name and renamed, so that processes planning
at the same time share the folder.
"""

from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

#: Environment variable naming the cache folder.
CACHE_VARIABLE = "SOLAR_PLANNER_CACHE"


def cache_folder() -> Path:
    """The planner's cache folder (module docstring)."""
    named = os.environ.get(CACHE_VARIABLE)
    if named:
        return Path(named).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "solar-planner"


def stored_arrays(kind: str, key: bytes, compute: Callable[[], dict]) -> dict:
    """``compute()``'s arrays by name, read from the cache when they were computed for the
    same ``key`` before (and stored there when not).

    Parameters
    ----------
    kind : the cache's sub-folder for this kind of entry
    key : everything the arrays depend on, as bytes
    compute : makes the arrays, a dict of name -> numpy array
    """
    path = cache_folder() / kind / f"{hashlib.sha256(key).hexdigest()}.npz"
    try:
        with np.load(path) as stored:
            return {name: stored[name] for name in stored.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        pass
    values = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(temporary, **values)
        temporary.replace(path)
    except OSError:
        pass  # a cache that cannot be written only costs the next run the computation
    return values
