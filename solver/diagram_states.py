"""The stationary states behind a Newton phase diagram: each point's contours, tensions, areas
and perimeters, in a file beside the diagram's JSON (``phase_diagram_<kind>_Ca<Ca>.states.npz``,
``states_path``).

The JSON holds what the explorer draws (``solver.phase_diagram``); the states are what a
continuation needs to start from a point (``stationary.continued_width``, the explorer's
"Recompute this W"). They stay out of the JSON: ~5 kB a point at N = 64, read only when a scan
asks for them, and binary (a contour read back is the contour that was solved, bit for bit).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .curve import Curve

__all__ = ["DiagramStates", "states_path", "save", "load"]

FORMAT = 1
"""Version of the file's layout: a reader refuses another."""


def states_path(diagram_path: str | Path) -> Path:
    """The states file beside the diagram file ``diagram_path`` (``….json`` → ``….states.npz``)."""
    p = Path(diagram_path)
    return p.with_name(p.stem + ".states.npz")


@dataclass(frozen=True)
class DiagramStates:
    """Per stationary point ``i``: its width ``W[i]``, ``delta_x[i]``, the diagram's branch id
    ``branch[i]``, contours ``curves[i]`` (particles × N × 2), tensions ``sigmas[i]``
    (particles × N for vesicles, particles × 0 for drops), and the reference ``area[i]`` and
    ``perimeter[i]`` its problem held. ``scene``: the diagram's base scene (kind, Ca, N, ν)."""

    kind: str
    Ca: float
    scene: dict
    W: np.ndarray
    delta_x: np.ndarray
    branch: np.ndarray
    curves: np.ndarray
    sigmas: np.ndarray
    area: np.ndarray
    perimeter: np.ndarray

    def __len__(self) -> int:
        return len(self.W)

    @property
    def N(self) -> int:
        return int(self.curves.shape[2])

    def contours(self, i: int) -> list[Curve]:
        return [Curve(np.array(c)) for c in self.curves[i]]

    def mismatch(self, scene) -> str | None:
        """Why these states cannot start a continuation for ``scene`` (a ``Scene``), or None.
        A stationary pair belongs to its kind, Ca, N and reduced area, and a continuation
        stays within the widths the states span."""
        if scene.kind != self.kind:
            return f"the states are for {self.kind}s, the scene has {scene.kind}s"
        if not math.isclose(float(scene.Ca), self.Ca, rel_tol=1e-9):
            return f"the states are for Ca = {self.Ca:g}, the scene has Ca = {scene.Ca:g}"
        if int(scene.N) != self.N:
            return f"the states are for N = {self.N}, the scene has N = {scene.N}"
        nu = self.scene.get("nu")
        if self.kind == "vesicle" and nu is not None and not math.isclose(
                float(scene.nu), float(nu), rel_tol=1e-9):
            return f"the states are for ν = {float(nu):g}, the scene has ν = {scene.nu:g}"
        if int(scene.n_particles) != self.curves.shape[1]:
            return (f"the states are for {self.curves.shape[1]} particles, the scene has "
                    f"{scene.n_particles}")
        lo, hi = float(self.W.min()), float(self.W.max())
        if scene.W is None or not lo <= float(scene.W) <= hi:
            return (f"W = {scene.W:g} lies outside the states' widths {lo:g} … {hi:g}: only a "
                    "scan of the width can find its pairs")
        return None


def save(path: str | Path, parts: list[dict], diagram) -> int:
    """Write the states of ``diagram``'s points (``stationary.diagram`` of ``parts``, which
    ``stationary.seeded_branches(keep_states=True)`` computed) to ``path``; returns how many.
    A point is found in the parts by its exact (W, ΔX): the diagram copies both from there."""
    by_point = {(float(p["W"]), float(p["delta_x"])): p["state"]
                for part in parts for p in part["points"] if "state" in p}
    rows = [(e, by_point[(float(e["W"]), float(e["delta_x"]))]) for e in diagram.eigenvalues
            if (float(e["W"]), float(e["delta_x"])) in by_point]
    if not rows:
        return 0
    np.savez_compressed(
        path, format=np.array(FORMAT),
        meta=np.array(json.dumps({"kind": diagram.kind, "Ca": diagram.Ca,
                                  "scene": diagram.scene})),
        W=np.array([e["W"] for e, _ in rows], dtype=float),
        delta_x=np.array([e["delta_x"] for e, _ in rows], dtype=float),
        branch=np.array([e["branch"] for e, _ in rows], dtype=np.int64),
        curves=np.array([s["curves"] for _, s in rows], dtype=float),
        sigmas=np.array([s["sigmas"] for _, s in rows], dtype=float),
        area=np.array([s["area"] for _, s in rows], dtype=float),
        perimeter=np.array([s["perimeter"] for _, s in rows], dtype=float))
    return len(rows)


def load(path: str | Path) -> DiagramStates:
    """The states in ``path`` (``save``'s format); ``ValueError`` naming the file if it is of
    another format or its arrays do not fit together."""
    with np.load(path, allow_pickle=False) as f:
        if "format" not in f or int(f["format"]) != FORMAT:
            raise ValueError(f"{Path(path).name}: not a states file of format {FORMAT}")
        meta = json.loads(str(f["meta"]))
        out = DiagramStates(meta["kind"], float(meta["Ca"]), dict(meta.get("scene", {})),
                            f["W"], f["delta_x"], f["branch"], f["curves"], f["sigmas"],
                            f["area"], f["perimeter"])
    n = len(out.W)
    shapes = [len(out.delta_x), len(out.branch), len(out.curves), len(out.sigmas),
              len(out.area), len(out.perimeter)]
    if any(s != n for s in shapes) or out.curves.ndim != 4 or out.curves.shape[3] != 2:
        raise ValueError(f"{Path(path).name}: arrays of {n} points do not fit together "
                         f"(lengths {shapes}, contours {out.curves.shape})")
    return out
