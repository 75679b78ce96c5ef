"""Make the repository root importable, so ``import planner`` works without installing, and
keep the suite's cache (compiled functions, sun tables) in a temporary folder of its own."""

import atexit
import os
import shutil
import sys
import tempfile
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

# not the user's cache: a run of the suite leaves nothing behind and reads nothing older
if "SOLAR_PLANNER_CACHE" not in os.environ:
    _CACHE = tempfile.mkdtemp(prefix="planner-test-cache-")
    os.environ["SOLAR_PLANNER_CACHE"] = _CACHE
    atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
