"""Progress of a long solve, one line per stage on standard error (``--quiet`` silences it).

The driver (:mod:`planner.ocp.drive`) tells its reporter of each stage it finishes: the
first guess, each ordering of events solved, each mesh refinement round.  The reporter
writes one line for each, with the elapsed wall time and the current arrival.
"""

from __future__ import annotations

import sys
import time


def _hours(seconds) -> str:
    if seconds is None or seconds != seconds or seconds in (float("inf"), float("-inf")):
        return "no arrival"
    return f"arrival {seconds / 3600.0:.4f} h"


class ProgressReporter:
    """Writes a line per stage of the solve: ``planner: [  3.1 s] mesh round 2: ...``.

    Parameters
    ----------
    stream : where to write (standard error by default)
    clock : the wall clock [s] (``time.perf_counter``)
    """

    def __init__(self, stream=None, clock=time.perf_counter):
        self.stream = stream
        self.clock = clock
        self.started = clock()
        self.lines = 0

    def __call__(self, stage: str, **facts) -> None:
        """Write one line for ``stage`` (``guess``, ``first mesh``, ``ordering``, ``mesh round``)."""
        words = []
        if stage == "guess":
            words.append(f"first guess: {facts.get('name')}")
            if facts.get("ordering"):
                words.append(f"events: {facts['ordering']}")
        else:
            title = f"mesh round {facts['round']}" if stage == "mesh round" else stage
            words.append(f"{title}: {facts.get('nodes', '?')} nodes, {_hours(facts.get('arrival_s'))}")
            if stage == "ordering" and facts.get("ordering"):
                words.append(facts["ordering"])
            if facts.get("deviation") is not None:
                words.append(f"re-simulation within {facts['deviation']:.1e}")
            if facts.get("status"):
                words.append(str(facts["status"]))
        self.write("; ".join(words))

    def write(self, text: str) -> None:
        """One line, with the elapsed wall time."""
        stream = self.stream or sys.stderr
        print(f"planner: [{self.clock() - self.started:6.1f} s] {text}", file=stream, flush=True)
        self.lines += 1
