"""Interval functions compiled to C once per machine, CasADi's interpreter as the fallback.

:func:`compiled` takes a CasADi function (the interval functions are ``SX``, the sun's and
the wind's splines ``MX``) and returns the same function with CasADi's just-in-time
compilation switched on.  CasADi then generates C for the function and for
every derivative it makes of it while building the NLP's derivatives for IPOPT (the
forward sweeps of the constraint Jacobian, the reverse sweep of the gradient, the
forward-over-reverse sweeps of the Hessian of the Lagrangian), each as one C function, and
calls the compiled code wherever the interpreter would have run.  The wrapper does not look
at the function's inputs or outputs: any function is compiled the same way.

The compiler is called through a small shell script that keeps every shared library it
builds in a cache folder, named by the CRC and the size of the generated source and checked
against a stored copy of that source byte for byte.  The generated source is the function's
structure (the car's, battery's and sun's numbers are inputs): the same model is compiled
once, and every later build of it, in this process or another, loads the library.  Cache
entries are written to a temporary name and renamed, so that processes planning at the
same time share the folder safely.

Environment variables:

``SOLAR_PLANNER_COMPILED``
    unset or ``auto``: a function is compiled at once when this machine's cache holds it
    already (a process compiled it before), and otherwise once the NLPs built in this
    process have called it :data:`MIN_USES` times per evaluation, summed over the phases
    of a race and over its builds (orderings, meshes, cases): a compile costs a second or
    two once per model and machine, the loading of a cached library a few hundredths of
    a second per process, and loaded, even the flat track's 80 intervals solve faster
    compiled; ``1``, ``true``, ``yes``,
    ``on`` or ``always``: every function; ``0``, ``false``, ``no`` or ``off``: none,
    CasADi's interpreter throughout.
``SOLAR_PLANNER_CACHE``
    the cache folder (:mod:`planner.cache`); default ``$XDG_CACHE_HOME/solar-planner``
    (``~/.cache/solar-planner``); the libraries are in a sub-folder per compiler and CasADi.
``SOLAR_PLANNER_CC``
    the C compiler; default the first of ``cc``, ``gcc``, ``clang`` on the ``PATH``.

Without a C compiler, a POSIX shell (``sh``, ``cksum``, ``cmp``, ``cp``) or CasADi 3.8 or
later (whose JIT writes its files into a given folder), or when a compile fails, the
functions are left to the interpreter and one line on standard error says why.  The compiler's flags (``-O1``) are measured: ``-O2`` and ``-O3`` took 2
and 4 times as long to compile the largest Hessian kernel and ran it no faster.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from functools import lru_cache
from pathlib import Path

import casadi as ca

from ..cache import CACHE_VARIABLE, cache_folder

#: Environment variable that chooses when to compile (module docstring).
MODE_VARIABLE = "SOLAR_PLANNER_COMPILED"
#: Its values that turn compilation off, and those that compile every function.
OFF, ALWAYS = ("0", "false", "no", "off"), ("1", "true", "yes", "on", "always")
#: Calls per NLP evaluation from which a function is compiled by default [-].
MIN_USES = 1000
#: Environment variable naming the file the compiling script leaves when Ctrl-C stops it.
INTERRUPT_VARIABLE = "SOLAR_PLANNER_INTERRUPTED"
#: Environment variable naming the C compiler.
COMPILER_VARIABLE = "SOLAR_PLANNER_CC"
#: Compilers tried, in order, when none is named.
COMPILERS = ("cc", "gcc", "clang")
#: Flags of every compile.
FLAGS = "-O1 -fPIC -shared"
#: Compiled functions kept in memory [-].
MEMORY = 64
#: Oldest CasADi whose JIT writes its files into a given folder.
MIN_CASADI = (3, 8)

#: The caching compiler: ``sh SCRIPT CACHE COMPILE SOURCE OBJECT`` leaves a shared library
#: of SOURCE at OBJECT, copied from CACHE when the same source was compiled before.
SCRIPT = r"""#!/bin/sh
set -e
cache=$1; compile=$2; source=$3; object=$4
# CasADi runs this through system(), which ignores Ctrl-C in the planner until it returns:
# a Ctrl-C that reaches this script is left in a file for the planner to read
trap 'if [ -n "$SOLAR_PLANNER_INTERRUPTED" ]; then : > "$SOLAR_PLANNER_INTERRUPTED"; fi; exit 130' INT
set -- $(cksum < "$source")
entry="$cache/$1-$2"
if [ -f "$entry.so" ] && cmp -s "$source" "$entry.c"; then
    cp "$entry.so" "$object"
    exit 0
fi
if ! $compile "$source" -o "$object" > "$cache/failure.log" 2>&1; then
    exit 1
fi
cp "$object" "$entry.so.$$" && mv -f "$entry.so.$$" "$entry.so"
cp "$source" "$entry.c.$$" && mv -f "$entry.c.$$" "$entry.c"
"""


class _State:
    """What this process has seen: why compiling failed (None while it works), whether
    that was said, the compiled functions, and how many functions were (not) compiled."""

    failure: str | None = None
    told = False
    #: compiled functions by the digest of their serialized form: a function built again
    #: (the next mesh, the next case) is the same object, with the derivatives made already
    made: dict = {}
    #: interpreted functions by the same digest, for the same reason
    shared: dict = {}
    #: calls per NLP evaluation asked for so far, by the same digest
    uses: dict = {}
    counts = {"compiled": 0, "interpreted": 0}


def _compiler() -> str | None:
    named = os.environ.get(COMPILER_VARIABLE)
    if named:
        return named
    return next((name for name in COMPILERS if shutil.which(name)), None)


def _casadi_version() -> tuple:
    return tuple(int(part) for part in ca.__version__.split(".")[:2] if part.isdigit())


def _quote(text) -> str:
    return "'" + str(text).replace("'", "'\\''") + "'"


@lru_cache(maxsize=8)
def _jit_options(cache: str, compiler: str) -> tuple[dict, Path]:
    """CasADi's JIT options that compile through the caching script, and its folder."""
    compile_command = f"{compiler} {FLAGS}"
    key = hashlib.sha256("\0".join((SCRIPT, compile_command, ca.__version__)).encode()).hexdigest()[:16]
    folder = Path(cache) / "compiled" / key
    work = folder / "work"
    work.mkdir(parents=True, exist_ok=True)
    script = folder / "compile.sh"
    if not script.is_file() or script.read_text() != SCRIPT:
        temporary = folder / f"compile.sh.{os.getpid()}"
        temporary.write_text(SCRIPT)
        temporary.replace(script)
    options = {
        "jit": True,
        "compiler": "shell",
        "jit_name": "interval",
        "jit_temp_suffix": True,
        "jit_options": {
            "directory": str(work) + os.sep,
            # the whole command is the script; CasADi appends the source and the object
            "compiler": f"sh {_quote(script)} {_quote(folder)} {_quote(compile_command)}",
            "compiler_setup": "",
            "compiler_output_flag": "",
            # the script leaves a shared library already: linking is a copy
            "linker": "cp",
            "linker_setup": "",
            "linker_output_flag": "",
        },
    }
    return options, folder


def _mode() -> str:
    value = os.environ.get(MODE_VARIABLE, "").strip().lower()
    return "off" if value in OFF else "always" if value in ALWAYS else "auto"


def _why_not() -> str | None:
    """Why this process cannot compile, or None."""
    if _State.failure is not None:
        return _State.failure
    if os.name != "posix" or not all(shutil.which(tool) for tool in ("sh", "cksum", "cmp", "cp")):
        return "compiled evaluation needs a POSIX shell"
    if _casadi_version() < MIN_CASADI:
        return f"compiled evaluation needs CasADi {MIN_CASADI[0]}.{MIN_CASADI[1]} or later (found {ca.__version__})"
    if _compiler() is None:
        return f"no C compiler found ({', '.join(COMPILERS)}; or name one in {COMPILER_VARIABLE})"
    if any(character.isspace() for character in str(cache_folder())):
        # CasADi passes the files' paths to the shell unquoted
        return f"the cache folder {cache_folder()} has a space in its path (name another in {CACHE_VARIABLE})"
    return None


def _tell(reason: str) -> None:
    """One line on standard error, once per process."""
    if not _State.told:
        _State.told = True
        print(f"planner: {reason}; the NLP's functions are evaluated by CasADi's interpreter (slower).", file=sys.stderr)


def _interpreted(function: ca.Function, digest: str) -> ca.Function:
    """The one interpreted function of this serialized form in the process: CasADi makes
    a function's derivatives once per object, and they cost most of an NLP's build."""
    _State.counts["interpreted"] += 1
    kept = _State.shared.get(digest)
    if kept is None:
        if len(_State.shared) >= MEMORY:
            _State.shared.pop(next(iter(_State.shared)))
        kept = _State.shared[digest] = function
    return kept


def compiled(function: ca.Function, uses: int = MIN_USES) -> ca.Function:
    """``function`` (an SX function, or an MX one such as a spline's) compiled with every
    derivative CasADi makes of it, or
    ``function`` itself where it is not worth it or this process cannot compile (module
    docstring).

    Parameters
    ----------
    function : a CasADi SX or MX function
    uses : how many times one evaluation of the NLP calls it (the intervals it is mapped
        over) [-]; the default compiles it at once
    """
    mode = _mode()
    folder = cache_folder()
    digest = hashlib.sha256(f"{folder}\0{_compiler()}\0{function.serialize()}".encode()).hexdigest()
    if mode == "off":
        return _interpreted(function, digest)
    # the uses add up over the phases of a race and its builds (orderings, meshes, cases)
    _State.uses[digest] = _State.uses.get(digest, 0) + int(uses)
    if mode == "auto" and _State.uses[digest] < MIN_USES and not _known(digest):
        return _interpreted(function, digest)
    reason = _why_not()
    if reason is not None:
        _tell(reason)
        return _interpreted(function, digest)
    made = _State.made.get(digest)
    if made is None:
        pressed = Path(folder) / f"interrupted.{os.getpid()}"
        os.environ[INTERRUPT_VARIABLE] = str(pressed)
        try:
            options, folder = _jit_options(str(folder), _compiler())
            symbols = function.mx_in() if function.is_a("MXFunction") else function.sx_in()
            made = ca.Function(
                function.name(), symbols, function.call(symbols), function.name_in(), function.name_out(), options
            )
        except (OSError, RuntimeError) as error:
            if _interrupted(pressed):
                raise KeyboardInterrupt from None
            if "Compilation failed" in str(error):
                _State.failure = f"the C compiler failed (its messages: {folder / 'failure.log'})"
            else:
                _State.failure = f"compiling failed ({type(error).__name__}: {str(error).splitlines()[0]})"
            _tell(_State.failure)
            return _interpreted(function, digest)
        if _interrupted(pressed):
            raise KeyboardInterrupt
        _remember(digest)
        if len(_State.made) >= MEMORY:
            _State.made.pop(next(iter(_State.made)))
        _State.made[digest] = made
    _State.counts["compiled"] += 1
    return made


def _known_marker(digest: str) -> Path:
    """The empty file that says this machine's cache holds the function of ``digest``."""
    _, folder = _jit_options(str(cache_folder()), _compiler())
    return folder / "known" / digest


def _known(digest: str) -> bool:
    """Whether a process compiled the function of ``digest`` into this machine's cache
    (loading it then costs far less than the interpreter would)."""
    return _why_not() is None and _known_marker(digest).is_file()


def _remember(digest: str) -> None:
    """Mark the function of ``digest`` as compiled into the cache (:func:`_known`)."""
    marker = _known_marker(digest)
    try:
        marker.parent.mkdir(exist_ok=True)
        marker.touch()
    except OSError:  # a read-only cache still serves what it holds
        pass


def _interrupted(pressed: Path) -> bool:
    """Whether the compiling script was stopped by Ctrl-C (it leaves ``pressed``), which
    the planner itself could not hear while CasADi waited for the script."""
    if not pressed.exists():
        return False
    pressed.unlink(missing_ok=True)
    return True


def is_compiled(function: ca.Function) -> bool:
    """True when ``function`` is one that :func:`compiled` compiled."""
    return any(made is function for made in _State.made.values())


def marker() -> tuple[int, int]:
    """The counts of compiled and interpreted functions so far, for :func:`evaluation`."""
    return _State.counts["compiled"], _State.counts["interpreted"]


def evaluation(since: tuple[int, int] = (0, 0)) -> str:
    """How the functions made since ``since`` (a :func:`marker`) are evaluated:
    ``"compiled"``, ``"interpreted"`` or ``"partly compiled"``."""
    fast, slow = (now - then for now, then in zip(marker(), since))
    if fast and slow:
        return "partly compiled"
    return "compiled" if fast else "interpreted"


def reset() -> None:
    """Forget a failed compile, the message about it, the compiled functions and the counts
    (for tests that change the environment)."""
    _State.failure = None
    _State.told = False
    _State.made.clear()
    _State.shared.clear()
    _State.uses.clear()
    _State.counts.update(compiled=0, interpreted=0)
