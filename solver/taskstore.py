"""Resumable tasks: a store of finished ones on disk and a runner that computes the rest, serially
or on a Dask client (the machinery of :mod:`solver.sweep`, which says what the tasks are).

A task is a JSON-ready spec (a dict); its result is a JSON-ready dict. The store keeps each
finished task as ``OUT/tasks/<key>.json`` (``key``: a hash of its spec and :data:`TASK_VERSION`),
written atomically, so a sweep killed at any moment and run again recomputes only what is missing
or failed. A runner given ``should_stop`` (``pairflow sweep`` under SIGINT / SIGTERM) ends early
once it says True, keeping the tasks finished before (:attr:`TaskRunner.interrupted`).
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

from .cancel import Cancelled, ShouldStop

__all__ = ["TASK_VERSION", "task_key", "TaskStore", "TaskRunner"]

TASK_VERSION = 3
"""Part of every task's key: bump it when a task's results would change for the same spec."""


def task_key(spec: dict) -> str:
    """The store's name of a task: 16 hex digits of the SHA-1 of its spec and the version."""
    text = json.dumps({**spec, "version": TASK_VERSION}, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


class TaskStore:
    """``OUT/tasks/<key>.json``: a finished task's spec and result (written atomically)."""

    def __init__(self, out: str | os.PathLike):
        self.dir = Path(out) / "tasks"
        self.dir.mkdir(parents=True, exist_ok=True)

    def load(self, spec: dict) -> dict | None:
        """The stored result of ``spec``, or None (none, or not this spec's)."""
        path = self.dir / f"{task_key(spec)}.json"
        if not path.exists():
            return None
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            return None  # a file cut short by a killed sweep: recompute
        return data if data.get("spec") == spec else None

    def save(self, spec: dict, done: dict) -> None:
        path = self.dir / f"{task_key(spec)}.json"
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"spec": spec, **done}, allow_nan=False))
        os.replace(tmp, path)


ProgressCallback = Callable[[int, int, int], None]
"""``on_progress(finished, total, failed)``: tasks finished (stored, computed or failed) of all
the tasks given so far, and how many of them failed."""


Follow = Callable[[dict, dict], list[dict]]
"""``follow(spec, result) -> further specs`` (:meth:`TaskRunner.run`)."""


POLL_S = 0.5
"""How often (s) a runner on Dask asks ``should_stop`` while it waits for its tasks."""


class TaskRunner:
    """Runs task specs with ``compute(spec) -> result``, skipping stored ones: serially here, or on
    a Dask ``client`` (``compute`` must then be a module-level function, to be pickled).

    ``should_stop()`` (if given) is asked between tasks, and on Dask every :data:`POLL_S` s; once
    True the runner cancels what is left and returns, :attr:`interrupted` set. Serially, a task
    that ends while a stop is asked is not stored, whatever it returned (``compute`` may have
    been given the same ``should_stop`` and cut short), and one that raises
    ``solver.cancel.Cancelled`` is neither stored nor failed: the next run computes them. (Dask
    workers are not given ``should_stop``: what they finish is whole, and stored.)"""

    def __init__(self, store: TaskStore, compute: Callable[[dict], dict], client=None,
                 on_progress: ProgressCallback | None = None, should_stop: ShouldStop = None):
        self.store, self.compute, self.client = store, compute, client
        self.on_progress = on_progress
        self.should_stop = should_stop
        self.interrupted = False
        self.total = self.finished = self.computed = 0
        self.failures: list[tuple[dict, str]] = []

    def _stopping(self) -> bool:
        if not self.interrupted and self.should_stop is not None and self.should_stop():
            self.interrupted = True
        return self.interrupted

    def _report(self) -> None:
        if self.on_progress is not None:
            self.on_progress(self.finished, self.total, len(self.failures))

    def run(self, specs: list[dict], follow: Follow | None = None,
            priority: int = 0) -> list[dict | None]:
        """The stored or computed result of every spec, in order (None for a failed task, and
        for those not computed when interrupted).

        ``follow(spec, result)``, if given, is called as each task's result arrives (stored ones
        first) and returns further specs, which run in the same call, submitted at once with
        ``priority`` above the tasks still queued (a sweep's fold tasks start as soon as the two
        scans they need are done, not after the last scan); their results follow ``specs``'s in
        the list returned, in the order they were added."""
        every: list[dict] = []
        out: list[dict | None] = []
        prios: list[int] = []
        todo: list[int] = []

        def add(new: list[dict], prio: int) -> None:
            stored: list[int] = []
            for spec in new:
                i = len(every)
                every.append(spec)
                out.append(self.store.load(spec))
                prios.append(prio)
                (todo if out[i] is None else stored).append(i)
            self.total += len(new)
            self.finished += len(stored)
            if new and len(every) > len(new):  # follow-up tasks: the total grew, say so
                self._report()
            for i in stored:
                followed(i)

        def followed(i: int) -> None:
            result = out[i]
            if follow is not None and result is not None:
                add(list(follow(every[i], result)), priority)

        add(list(specs), 0)
        self._report()
        if self._stopping():
            return out
        if self.client is None:
            while todo:
                i = max(todo, key=lambda j: (prios[j], -j))  # first come within a priority
                todo.remove(i)
                spec = every[i]
                out[i] = self._finish(spec, lambda spec=spec: self.compute(spec))
                if self._stopping():
                    break
                followed(i)
            return out
        from distributed import wait

        futures: dict = {}

        def submit() -> None:
            while todo:
                i = todo.pop(0)
                fut = self.client.submit(self.compute, every[i], pure=False, priority=prios[i],
                                         key=f"pairflow-{task_key(every[i])}")
                futures[fut] = i
                pending.add(fut)

        pending: set = set()
        submit()
        while pending:
            if self._stopping():
                self.client.cancel(list(pending))
                break
            try:  # a timeout, not a blocking wait: the signal's flag is asked every POLL_S
                done, pending = wait(pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                continue
            for fut in sorted(done, key=futures.__getitem__):
                i = futures[fut]
                out[i] = self._finish(every[i], fut.result)
                followed(i)
            submit()
        return out

    def _finish(self, spec: dict, get) -> dict | None:
        try:
            done = get()
        except Cancelled:  # stopped inside the task: not finished, not failed
            self.interrupted = True
            return None
        except Exception as exc:  # a task's own failure must not end the sweep
            self.finished += 1
            self.failures.append((spec, f"{type(exc).__name__}: {exc}"))
            self._report()
            return None
        if self.client is None and self._stopping():
            return None  # it may have been cut short by the stop: computed again next time
        self.finished += 1
        self.store.save(spec, done)
        self.computed += 1
        self._report()
        return done
