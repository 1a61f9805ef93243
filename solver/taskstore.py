"""Resumable tasks: a store of finished ones on disk and a runner that computes the rest, serially
or on a Dask client (the machinery of :mod:`solver.sweep`, which says what the tasks are).

A task is a JSON-ready spec (a dict); its result is a JSON-ready dict. The store keeps each
finished task as ``OUT/tasks/<key>.json`` (``key``: a hash of its spec and :data:`TASK_VERSION`),
written atomically, so a sweep killed at any moment and run again recomputes only what is missing
or failed.
"""
from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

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


class TaskRunner:
    """Runs task specs with ``compute(spec) -> result``, skipping stored ones: serially here, or on
    a Dask ``client`` (``compute`` must then be a module-level function, to be pickled)."""

    def __init__(self, store: TaskStore, compute: Callable[[dict], dict], client=None,
                 on_progress: ProgressCallback | None = None):
        self.store, self.compute, self.client = store, compute, client
        self.on_progress = on_progress
        self.total = self.finished = self.computed = 0
        self.failures: list[tuple[dict, str]] = []

    def _report(self) -> None:
        if self.on_progress is not None:
            self.on_progress(self.finished, self.total, len(self.failures))

    def run(self, specs: list[dict]) -> list[dict | None]:
        """The stored or computed result of every spec, in order (None for a failed task)."""
        out: list[dict | None] = [None] * len(specs)
        todo = []
        for i, spec in enumerate(specs):
            done = self.store.load(spec)
            if done is not None:
                out[i] = done
            else:
                todo.append(i)
        self.total += len(specs)
        self.finished += len(specs) - len(todo)
        self._report()
        if self.client is None:
            for i in todo:
                out[i] = self._finish(specs[i], lambda i=i: self.compute(specs[i]))
            return out
        from distributed import as_completed

        futures = {self.client.submit(self.compute, specs[i],
                                      key=f"pairflow-{task_key(specs[i])}", pure=False): i
                   for i in todo}
        for fut in as_completed(futures):
            i = futures[fut]
            out[i] = self._finish(specs[i], fut.result)
        return out

    def _finish(self, spec: dict, get) -> dict | None:
        self.finished += 1
        try:
            done = get()
        except Exception as exc:  # a task's own failure must not end the sweep
            self.failures.append((spec, f"{type(exc).__name__}: {exc}"))
            self._report()
            return None
        self.store.save(spec, done)
        self.computed += 1
        self._report()
        return done
