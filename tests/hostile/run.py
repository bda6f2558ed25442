"""Run the whole hostile sample of hardening round 3 (tests/hostile/cases.py) and print, case by
case, handled or not, then the counts per owner (the branch that wrote the cases); exit 1 if any
case is not handled.

    python tests/hostile/run.py [-k SUBSTRING] [--json FILE]

Each case runs in a fresh folder under a temporary directory, in one worker process (command
lines through click's CliRunner, scenarios with their own subprocesses where they need two
processes); a case that outlives its time limit is counted as not handled ("hung") and its
worker replaced.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cases import Case, Outcome, command_cases, run_case, run_scenario, scenarios  # noqa: E402


def _all():
    return [*command_cases(), *scenarios()]


def _serve(connection) -> None:
    """The worker: run each case index it is sent (commands in-process: imports paid once).
    (A plain process, not a Pool's: a daemonic worker could not start a sweep's own workers.)"""
    import cases

    cases.IN_PROCESS = True
    everything = _all()
    while True:
        message = connection.recv()
        if message is None:
            return
        index, root = message
        case = everything[index]
        outcome = run_case(case, Path(root)) if isinstance(case, Case) else run_scenario(case, Path(root))
        connection.send((outcome.handled, outcome.note, outcome.seconds))


class _Worker:
    def __init__(self, context):
        self.connection, child = context.Pipe()
        self.process = context.Process(target=_serve, args=(child,), daemon=False)
        self.process.start()

    def run(self, index, root, timeout):
        self.connection.send((index, root))
        if not self.connection.poll(timeout):
            raise TimeoutError
        return self.connection.recv()

    def stop(self, kill=False):
        if kill:
            self.process.kill()  # (this worker only, by its own process object)
        else:
            self.connection.send(None)
        self.process.join(30)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("-k", default="", help="only the cases whose category or name holds this")
    parser.add_argument("--json", help="write the outcomes to this file")
    args = parser.parse_args()
    everything = _all()
    chosen = [i for i, c in enumerate(everything) if args.k.lower() in f"{c.category} {c.name}".lower()]
    outcomes = []
    started = time.perf_counter()
    context = multiprocessing.get_context("spawn")
    worker = _Worker(context)
    with tempfile.TemporaryDirectory(prefix="hostile-") as root:
        for i in chosen:
            case = everything[i]
            try:
                handled, note, seconds = worker.run(i, root, case.timeout)
            except (TimeoutError, EOFError, OSError) as exc:
                worker.stop(kill=True)  # (the hung or dead case's worker; a new one for the next case)
                worker = _Worker(context)
                why = f"hung (> {case.timeout:g} s)" if isinstance(exc, TimeoutError) else "the worker died"
                handled, note, seconds = False, why, case.timeout
            outcome = Outcome(case, handled, note, seconds)
            outcomes.append(outcome)
            mark = "handled    " if outcome.handled else "NOT HANDLED"
            print(f"{mark} [{case.owner:6}] {case.category:17} {case.name:48} {outcome.seconds:6.1f} s  {outcome.note}",
                  flush=True)
    worker.stop()
    print()
    for owner in dict.fromkeys(o.case.owner for o in outcomes):  # every owner, in the cases' order
        mine = [o for o in outcomes if o.case.owner == owner]
        if mine:
            n = sum(o.handled for o in mine)
            print(f"{owner:6}: {n} handled, {len(mine) - n} not handled, of {len(mine)}")
    total = sum(o.handled for o in outcomes)
    print(f"all   : {total} handled, {len(outcomes) - total} not handled, of {len(outcomes)} "
          f"({time.perf_counter() - started:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps(
            [{"category": o.case.category, "name": o.case.name, "owner": o.case.owner, "handled": o.handled,
              "note": o.note, "seconds": round(o.seconds, 2)} for o in outcomes], indent=1))
    return 0 if all(o.handled for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
