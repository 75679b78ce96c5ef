"""Make the repository root importable, so ``import planner`` works without installing, and
keep the suite's cache (compiled functions, sun tables) in a folder of its own."""

import os
import sys
import tempfile
from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

# Not the user's cache. Kept between runs (its entries are keyed by everything they depend
# on, so an older one is never wrong), and not deleted at exit: CasADi removes the compiled
# functions' temporary files only as the interpreter shuts down, after any exit handler.
if "SOLAR_PLANNER_CACHE" not in os.environ:
    _USER = os.getuid() if hasattr(os, "getuid") else "user"
    os.environ["SOLAR_PLANNER_CACHE"] = str(Path(tempfile.gettempdir()) / f"planner-test-cache-{_USER}")
