"""What one browser tab may ask this server to compute, checked before any costly work.

The Scene's own rules (solver.scene) accept anything a headless run can do, up to N = 4096 and 32
particles. One step of a pair at N = 2048 needs 1.9 GB, and only validating a scene of
32 × 4096 nodes took minutes of the server's CPU. A served page therefore checks an uploaded or
edited scene's size first, on the raw values, before building the Scene:
:meth:`TabLimits.check` raises a :class:`~solver.scene.SceneError` that gives the node count,
the limit, the option that sets it and the memory a step would take. ``pairflow serve
--max-nodes`` sets :data:`LIMITS` for every session of the process.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from pairflow.solver.fields import MAX_NODES, MAX_PARTICLES
from pairflow.solver.scene import SceneError

__all__ = ["TabLimits", "LIMITS", "MAX_TAB_NODES", "step_memory_bytes"]

MAX_TAB_NODES = 1024
"""Boundary nodes (N × particles) a tab may simulate. One step's memory grows as the square of
the nodes (dense blocks of the implicit solve): measured 200 MB for 2 × 512 and 1.9 GB for
2 × 2048 (issue 15). 1024 covers every accuracy preset with up to 32 particles at N = 32, or a
pair at N = 512."""
STEP_BYTES_PER_NODE2 = 190.0
"""Bytes of one step's working memory per (node count)²: the 2 × 512 measurement above, the
largest per node² of the three measured (2 × 1024: 135, 2 × 2048: 113)."""


def step_memory_bytes(nodes: int) -> float:
    """About how much memory one step of ``nodes`` boundary nodes needs
    (:data:`STEP_BYTES_PER_NODE2`)."""
    return STEP_BYTES_PER_NODE2 * float(nodes) ** 2


def _size(value) -> int | None:
    """``value`` as a count, or None if it is no count at all (the Scene then refuses it with
    its own message, before any costly work: its fields are checked one by one first)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if not math.isfinite(value) or value < 1:
        return None
    return int(value)


class TabLimits:
    """At most ``max_nodes`` boundary nodes (N × particles) per tab."""

    def __init__(self, max_nodes: int = MAX_TAB_NODES):
        self.max_nodes = max_nodes

    def configure(self, max_nodes: int | None) -> None:
        self.max_nodes = int(max_nodes or MAX_TAB_NODES)

    def check(self, data: Mapping[str, Any]) -> None:
        """Refuse a scene's raw values (a Scene's dict, or an uploaded JSON's) whose size is
        beyond this server's limits. Missing values are the Scene's to default."""
        N = _size(data.get("N", 1))
        particles = _size(data.get("n_particles", 1))
        if N is None or particles is None or N > MAX_NODES or particles > MAX_PARTICLES:
            return  # the Scene's field checks refuse it, naming the field's own range
        nodes = N * particles
        if nodes > self.max_nodes:
            gb = step_memory_bytes(nodes) / 1e9
            raise SceneError(
                f"N × particles = {N} × {particles} = {nodes} boundary nodes is beyond this "
                f"server's limit of {self.max_nodes} per browser tab (pairflow serve "
                f"--max-nodes): one step would need about {gb:.2g} GB. Choose a smaller N or "
                "fewer particles, or run it headless with `pairflow run --scene FILE`")


LIMITS = TabLimits()
