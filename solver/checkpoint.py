"""Checkpoints of a :class:`~solver.simulation.Simulation` and the run directory's files.

A checkpoint holds everything a run needs to continue bit-for-bit (with step doubling; the BDF2
scheme's memory of past states is not in it and restarts, :mod:`solver.headless`): the scene
(JSON), every particle's nodes, multipliers and reference speeds, ``t``, the frame ``offset``,
the next step ``dt``, the rejected-step count, the initial area / perimeter / reduced area the
errors are measured against, the whole history and the run driver's position on the output grid
(``next_output``, see :mod:`solver.headless`). :func:`restore` puts a checkpoint back into a freshly
built ``Simulation`` of the same scene.

Files (all written atomically: a temporary file in the same directory, then ``os.replace``, so a
reader or a crash never sees half a file):

- ``checkpoint.npz``: :data:`CHECKPOINT_VERSION`; arrays ``format`` (``"pairflow-checkpoint"``),
  ``version``, ``scene`` (JSON text), ``t``, ``offset``, ``dt``, ``rejected``, ``next_output``,
  ``n_particles``, ``nodes_k`` (N, 2) in the moving frame, ``multipliers_k``,
  ``reference_speeds_k``,
  ``area0``, ``perimeter0``, ``nu0``, ``history_cap``, ``history_<column>`` for every
  ``History.COLUMNS`` and ``history_centroids`` (rows, n, 2; lab frame). Read with
  ``np.load(path, allow_pickle=False)``.
- ``history.csv``: :meth:`History.to_csv`: a header line, then one row per accepted step (and
  the initial state): ``History.COLUMNS`` then ``x1_k, x2_k`` (lab-frame area centroid of
  particle k), ``%.17g`` (exact round trip; ``nan`` where undefined).
- ``shapes.npz``: ``contour_k`` (N, 2) lab-frame nodes of particle k, ``t``, ``delta_x``.
- ``scene.json``: :meth:`Scene.to_json`.

Note for the lead: :func:`restore` sets ``Simulation`` attributes directly (``state``, ``dt``,
``rejected``, ``history``, ``area0``, ``perimeter0``, ``nu0``, ``stopped``). A
``Simulation.restore(...)`` / ``Simulation.checkpoint()`` pair would own that knowledge.
"""
from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "CHECKPOINT_VERSION",
    "CHECKPOINT_FILE",
    "HISTORY_FILE",
    "SHAPES_FILE",
    "SCENE_FILE",
    "CheckpointError",
    "Checkpoint",
    "capture",
    "restore",
    "load",
    "atomic_write",
    "remove_stale_temporaries",
    "RUN_FILES",
    "write_checkpoint",
    "write_history_csv",
    "history_header",
    "write_shapes",
    "write_scene",
]

CHECKPOINT_VERSION = 1
CHECKPOINT_FILE = "checkpoint.npz"
HISTORY_FILE = "history.csv"
SHAPES_FILE = "shapes.npz"
SCENE_FILE = "scene.json"
RUN_FILES = (CHECKPOINT_FILE, HISTORY_FILE, SHAPES_FILE, SCENE_FILE)
"""The files of a run directory, each written by :func:`atomic_write`."""
_FORMAT = "pairflow-checkpoint"


class CheckpointError(ValueError):
    """A checkpoint that cannot be read or does not belong to the scene at hand."""


@dataclass
class Checkpoint:
    """The arrays of one checkpoint (``arrays``: name → array, as written to the ``.npz``)."""

    arrays: dict

    @property
    def t(self) -> float:
        return float(self.arrays["t"])

    @property
    def scene_json(self) -> str:
        return str(self.arrays["scene"])

    @property
    def next_output(self) -> int:
        return int(self.arrays["next_output"])


def capture(sim, next_output: int, *, dt: float | None = None,
            rejected: int | None = None) -> Checkpoint:
    """A checkpoint of ``sim`` as it is now (``dt`` / ``rejected`` override the sim's values, for
    a checkpoint of the moment before a step that changed them)."""
    st = sim.state
    n = len(st.curves)
    a: dict[str, np.ndarray] = {
        "format": np.array(_FORMAT),
        "version": np.array(CHECKPOINT_VERSION),
        "scene": np.array(sim.scene.to_json()),
        "t": np.array(float(st.t)),
        "offset": np.array(float(st.offset)),
        "dt": np.array(float(sim.dt if dt is None else dt)),
        "rejected": np.array(int(sim.rejected if rejected is None else rejected)),
        "next_output": np.array(int(next_output)),
        "n_particles": np.array(n),
        "area0": np.array(sim.area0, dtype=float),
        "perimeter0": np.array(sim.perimeter0, dtype=float),
        "nu0": np.array(sim.nu0, dtype=float),
        "history_cap": np.array(int(sim.history.cap)),
    }
    for k in range(n):
        a[f"nodes_{k}"] = np.array(st.curves[k].nodes, dtype=float)
        a[f"multipliers_{k}"] = np.array(st.multipliers[k], dtype=float).reshape(-1)
        a[f"reference_speeds_{k}"] = np.array(st.reference_speeds[k], dtype=float)
    h = sim.history
    for name in h.COLUMNS:
        a[f"history_{name}"] = np.array([r[h.COLUMNS.index(name)] for r in h.rows], dtype=float)
    a["history_centroids"] = np.array(h.centroids, dtype=float).reshape(len(h.rows), n, 2)
    return Checkpoint(a)


def load(path: str | os.PathLike) -> Checkpoint:
    """Read ``checkpoint.npz``; :class:`CheckpointError` says what is wrong with a bad one."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise CheckpointError(f"no checkpoint {path} to resume from") from None
    except (OSError, ValueError) as e:
        raise CheckpointError(f"checkpoint {path} cannot be read: {e}") from None
    if str(arrays.get("format", "")) != _FORMAT:
        raise CheckpointError(f"{path} is not a pairflow checkpoint")
    version = int(arrays.get("version", -1))
    if version != CHECKPOINT_VERSION:
        raise CheckpointError(f"checkpoint {path} has version {version}; this code reads "
                              f"version {CHECKPOINT_VERSION}")
    required = ["scene", "t", "offset", "dt", "rejected", "next_output", "n_particles", "area0",
                "perimeter0", "nu0", "history_cap", "history_centroids"]
    n = int(arrays.get("n_particles", -1))
    for k in range(max(n, 0)):
        required += [f"nodes_{k}", f"multipliers_{k}", f"reference_speeds_{k}"]
    missing = [k for k in required if k not in arrays]
    if missing:
        raise CheckpointError(f"checkpoint {path} lacks {', '.join(missing)}")
    return Checkpoint(arrays)


def restore(sim, ckpt: Checkpoint) -> None:
    """Put ``ckpt`` into ``sim`` (built from the same scene): state, dt, counters, history."""
    from . import stepper
    from .curve import Curve

    a = ckpt.arrays
    n = int(a["n_particles"])
    if n != len(sim.state.curves):
        raise CheckpointError(f"checkpoint has {n} particles, the scene {len(sim.state.curves)}")
    curves, mults, refs = [], [], []
    for k in range(n):
        nodes = a[f"nodes_{k}"]
        if nodes.shape != sim.state.curves[k].nodes.shape:
            raise CheckpointError(f"checkpoint particle {k} has nodes of shape {nodes.shape}, the "
                                  f"scene {sim.state.curves[k].nodes.shape}")
        curves.append(Curve(nodes))
        mults.append(np.array(a[f"multipliers_{k}"], dtype=float))
        refs.append(np.array(a[f"reference_speeds_{k}"], dtype=float))
    sim.state = stepper.State(curves, mults, refs, float(a["t"]), float(a["offset"]))
    sim.dt = float(a["dt"])
    sim.rejected = int(a["rejected"])
    sim.area0 = np.array(a["area0"], dtype=float)
    sim.perimeter0 = np.array(a["perimeter0"], dtype=float)
    sim.nu0 = np.array(a["nu0"], dtype=float)
    sim.stopped = None
    history = type(sim.history)(int(a["history_cap"]))
    cols = [a[f"history_{name}"] for name in history.COLUMNS]
    rows = len(cols[0]) if cols else 0
    history.rows = [tuple(float(c[i]) for c in cols) for i in range(rows)]
    cents = a["history_centroids"]
    history.centroids = [np.array(cents[i]) for i in range(rows)]
    sim.history = history


# --- files ------------------------------------------------------------------------------------


def atomic_write(path: str | os.PathLike, write) -> None:
    """Call ``write(binary_file)`` on a temporary file next to ``path``, then ``os.replace`` it."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; give it a normal file's mode
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def remove_stale_temporaries(directory: str | os.PathLike) -> list[Path]:
    """Delete the temporary files that :func:`atomic_write` leaves behind when the process is
    killed mid-write (SIGKILL: no ``except`` runs); -> the paths removed. Only names of the form
    ``.<file>.<random>.tmp`` for the files of a run directory are touched."""
    directory = Path(directory)
    removed: list[Path] = []
    if not directory.is_dir():
        return removed
    for name in RUN_FILES:
        for stale in directory.glob(f".{name}.*.tmp"):
            try:
                stale.unlink()
            except OSError:
                continue
            removed.append(stale)
    return removed


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_checkpoint(path: str | os.PathLike, ckpt: Checkpoint) -> None:
    atomic_write(path, lambda f: np.savez(f, **ckpt.arrays))


def history_header(history, n_particles: int) -> list[str]:
    """The columns of ``history.csv`` (:meth:`History.csv_header`)."""
    return history.csv_header(n_particles)


def write_history_csv(path: str | os.PathLike, history, n_particles: int) -> None:
    """``history.csv``, atomically: :meth:`History.to_csv`."""
    history.to_csv(path, n_particles)


def write_shapes(path: str | os.PathLike, sim) -> None:
    """``shapes.npz``: lab-frame ``contour_k``, ``t`` and ``delta_x`` of ``sim``'s state."""
    arrays = {f"contour_{k}": c for k, c in enumerate(sim.state_lab())}
    arrays["t"] = np.array(float(sim.state.t))
    dx = sim.delta_x()
    arrays["delta_x"] = np.array(float(dx) if dx is not None else math.nan)
    atomic_write(path, lambda f: np.savez(f, **arrays))


def write_scene(path: str | os.PathLike, scene) -> None:
    text = (scene.to_json() + "\n").encode("utf-8")
    atomic_write(path, lambda f: f.write(text))
