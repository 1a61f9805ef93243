"""The phase diagram of one (kind, Ca): the scans of :mod:`solver.branches`, the branches
continued through them and the folds of :mod:`solver.folds`, with its JSON format (the files in
``static/`` that the explorer shows, and ``pairflow sweep``'s output)."""
from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field

from .branches import Branch, WidthScan, _num, _w_out, link_branches, width_order
from .folds import Fold


@dataclass
class PhaseDiagram:
    """Stationary interdistances of one (kind, Ca) against W: the scans, the branches continued
    through them, the folds, the base scene (``scene``: a dict, ``Scene.from_dict``) and the wall
    time of the whole computation. Diagrams solved directly (``stationary.diagram``, ``pairflow
    sweep --analysis newton``) also carry ``eigenvalues``: per stationary point its pair rate
    dΔU/dΔX (1/τc; ``{W, delta_x, pair_rate, branch}``, and ``shape``: the leading resolved
    shape eigenvalues as ``[re, im]`` where computed); and any diagram may carry a
    ``fold_line``: ``{Ca, W, delta_x}`` of its fold followed in Ca (``solver.fold_line``)."""

    kind: str
    Ca: float
    scans: list[WidthScan]
    branches: list[Branch]
    folds: list[Fold]
    wall_time_s: float
    scene: dict = field(default_factory=dict)
    eigenvalues: list[dict] = field(default_factory=list)
    fold_line: list[dict] = field(default_factory=list)

    @classmethod
    def from_scans(cls, scans: list[WidthScan], folds: Sequence[Fold] = (),
                   wall_time_s: float = 0.0, scene: dict | None = None) -> PhaseDiagram:
        s0 = scans[0]
        return cls(s0.kind, s0.Ca, sorted(scans, key=width_order),
                   link_branches(scans), list(folds), wall_time_s, scene or s0.scene)

    def points(self) -> list[dict]:
        """Every stationary point as ``{kind, Ca, W, delta_x, stable, error, branch}`` (an error
        never estimated as None, as in the JSON)."""
        return [{"kind": self.kind, "Ca": self.Ca, "W": w, "delta_x": x, "stable": b.stable,
                 "error": _num(e), "branch": b.id} for b in self.branches for w, x, e in b.points]

    def to_dict(self) -> dict:
        return {"kind": self.kind, "Ca": self.Ca, "scene": self.scene,
                "wall_time_s": self.wall_time_s,
                "widths": [_w_out(s.W) for s in self.scans],
                "branches": [b.to_dict() for b in self.branches],
                "folds": [f.to_dict() for f in self.folds],
                "scans": [s.to_dict() for s in self.scans],
                "eigenvalues": [{k: _num(v) if isinstance(v, float) else v for k, v in e.items()}
                                for e in self.eigenvalues],
                "fold_line": list(self.fold_line)}

    @classmethod
    def from_dict(cls, d: dict) -> PhaseDiagram:
        return cls(d["kind"], float(d["Ca"]), [WidthScan.from_dict(s) for s in d["scans"]],
                   [Branch.from_dict(b) for b in d["branches"]],
                   [Fold.from_dict(f) for f in d["folds"]], float(d["wall_time_s"]),
                   d.get("scene", {}), list(d.get("eigenvalues", [])),
                   list(d.get("fold_line", [])))

    def to_json(self, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_json(cls, text: str) -> PhaseDiagram:
        return cls.from_dict(json.loads(text))
