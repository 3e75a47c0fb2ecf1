"""Golden poses: a replay's joint positions and rotations at every tick, kept compactly and
compared with a tolerance that holds on any CPU (DESIGN §2, determinism).

"Deterministic" here means two things. On the same machine with the same package versions a
replay gives the same bytes (its ``poses_sha256``, printed for information). On another CPU
numba's safe fastmath flags (``reassoc``, ``contract``: DESIGN §2, jit policy) let the compiler
reorder sums and fuse multiply-adds, which moves joints by about 1e-9 of the body's size; so
golden files compare values, never hashes:

- a joint's position may differ by at most ``POSITION_TOLERANCE`` (1e-6) of the body size (the
  largest extent of the golden's joint positions over all ticks): a thousand times the fastmath
  differences, and still a thousandth of a pixel when the whole body fills a 1080-pixel view;
- a joint's world rotation may differ by at most ``ANGLE_TOLERANCE`` (1e-6 rad) from the golden.

Storage (``encode_poses``): positions are rounded to ``1e-7`` of the body size and rotation
components to ``1e-7``, as integers, differenced along the ticks (a joint that does not move
stores zeros) and written into one compressed ``.npz``; the rounding takes at most a twentieth of
the position tolerance and a fifth of the angle tolerance (``2 * |dq|`` for a small ``dq``).

Used by ``tests/golden`` and meant for any command that checks a run against a golden file.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from animesh.components.quat import angle_between

POSITION_TOLERANCE = 1e-6   # of the body size
ANGLE_TOLERANCE = 1e-6      # radians
STORAGE_STEP = 1e-7         # positions: of the body size; rotations: per quaternion component


def body_size(positions: np.ndarray) -> float:
    """Largest extent of the axis-aligned box around every joint at every tick.

    positions : (T, J, 3) float64 world positions (a replay's ``world_positions``)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if p.size == 0 or not np.all(np.isfinite(p)):
        raise ValueError("body size needs at least one finite joint position")
    size = float(np.max(np.ptp(p, axis=0)))
    return size if size > 0.0 else 1.0


def encode_poses(positions: np.ndarray, rotations: np.ndarray, body: float) -> dict[str, np.ndarray]:
    """Arrays for a ``.npz``: integer tick-to-tick differences of the rounded values.

    positions : (T, J, 3) float64; rotations : (T, J, 4) float64 quaternions (x, y, z, w);
    body : the body size (``body_size(positions)``). Returns {"position_delta", "rotation_delta":
    (T, J, 3|4) int32 or int64, "position_step", "rotation_step": () float64}."""
    positions = np.asarray(positions, dtype=np.float64)
    rotations = np.asarray(rotations, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3 or rotations.shape != positions.shape[:2] + (4,):
        raise ValueError(f"poses must be (T, J, 3) and (T, J, 4), got {positions.shape} and {rotations.shape}")
    p_step, r_step = STORAGE_STEP * float(body), STORAGE_STEP
    return {"position_delta": _delta(np.rint(positions / p_step)), "rotation_delta": _delta(np.rint(rotations / r_step)),
            "position_step": np.float64(p_step), "rotation_step": np.float64(r_step)}


def decode_poses(arrays) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`encode_poses`: (positions (T, J, 3), rotations (T, J, 4)) float64."""
    pos = np.cumsum(np.asarray(arrays["position_delta"], np.int64), axis=0) * float(arrays["position_step"])
    rot = np.cumsum(np.asarray(arrays["rotation_delta"], np.int64), axis=0) * float(arrays["rotation_step"])
    return pos, rot


def _delta(q: np.ndarray) -> np.ndarray:
    d = np.diff(q.astype(np.int64), axis=0, prepend=0)
    small = d.size == 0 or np.abs(d).max() < 2**31 - 1
    return d.astype(np.int32 if small else np.int64)


def save_cases(path, cases: dict[str, tuple[np.ndarray, np.ndarray, float]]) -> None:
    """Write {case: (positions, rotations, body)} into one compressed ``.npz`` (keys ``case/field``)."""
    arrays = {}
    for name, (pos, rot, body) in cases.items():
        for key, value in encode_poses(pos, rot, body).items():
            arrays[f"{name}/{key}"] = value
        arrays[f"{name}/body_size"] = np.float64(body)
    with open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def load_cases(path) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    """Read what :func:`save_cases` wrote: {case: (positions, rotations, body)}."""
    with np.load(Path(path), allow_pickle=False) as z:
        names = sorted({k.rsplit("/", 1)[0] for k in z.files})
        out = {}
        for name in names:
            fields = {k.rsplit("/", 1)[1]: z[k] for k in z.files if k.rsplit("/", 1)[0] == name}
            pos, rot = decode_poses(fields)
            out[name] = (pos, rot, float(fields["body_size"]))
        return out


@dataclass
class PoseComparison:
    """Where and how much a run's poses differ from a golden's. Distances are in the poses'
    units; ``worst_*`` are (amount, joint name, tick) or None when nothing was compared."""
    body: float
    position_tolerance: float            # absolute: POSITION_TOLERANCE * body
    angle_tolerance: float
    shape_problem: str | None = None
    worst_position: tuple[float, str, int] | None = None
    worst_angle: tuple[float, str, int] | None = None
    positions_over: int = 0              # joint-ticks beyond the position tolerance
    angles_over: int = 0
    first_over: list[str] = field(default_factory=list)   # up to 5 "joint at tick t: ..." lines

    @property
    def ok(self) -> bool:
        return self.shape_problem is None and self.positions_over == 0 and self.angles_over == 0

    def summary(self) -> str:
        """One line: what differs, where and how much (or that all is within tolerance)."""
        if self.shape_problem:
            return self.shape_problem
        pos = (f"largest joint move {self.worst_position[0]:.3g} ({self.worst_position[0] / self.body:.2g} of the "
               f"body size {self.body:.4g}) at {self.worst_position[1]}, tick {self.worst_position[2]}"
               if self.worst_position else "no positions")
        ang = (f"largest rotation change {self.worst_angle[0]:.3g} rad at {self.worst_angle[1]}, tick {self.worst_angle[2]}"
               if self.worst_angle else "no rotations")
        verdict = ("within tolerance" if self.ok else
                   f"{self.positions_over} joint-ticks beyond {self.position_tolerance:.3g} (position), "
                   f"{self.angles_over} beyond {self.angle_tolerance:.3g} rad (rotation)")
        return f"{verdict}; {pos}; {ang}"


def compare_poses(want_positions, want_rotations, got_positions, got_rotations, joint_names, body: float,
                  position_tolerance: float = POSITION_TOLERANCE, angle_tolerance: float = ANGLE_TOLERANCE,
                  ) -> PoseComparison:
    """Compare every tick's joint positions (within ``position_tolerance`` of ``body``) and world
    rotations (within ``angle_tolerance`` radians) of a run against a golden.

    want_positions, got_positions : (T, J, 3) float64; want_rotations, got_rotations : (T, J, 4)
    float64 quaternions (x, y, z, w; q and -q are the same rotation); joint_names : J names;
    body : the golden's body size (:func:`body_size`)."""
    wp, gp = np.asarray(want_positions, np.float64), np.asarray(got_positions, np.float64)
    wr, gr = np.asarray(want_rotations, np.float64), np.asarray(got_rotations, np.float64)
    names = [str(n) for n in joint_names]
    out = PoseComparison(body=float(body), position_tolerance=position_tolerance * float(body),
                         angle_tolerance=angle_tolerance)
    if wp.shape != gp.shape or wr.shape != gr.shape or wp.shape[:2] != wr.shape[:2] or wp.shape[1] != len(names):
        out.shape_problem = (f"shapes differ: golden {wp.shape[0]} ticks × {wp.shape[1]} joints, "
                             f"this run {gp.shape[0]} ticks × {gp.shape[1]} joints")
        return out
    if wp.size == 0:
        return out
    move = np.linalg.norm(gp - wp, axis=-1)
    move = np.where(np.isfinite(move), move, np.inf)          # a NaN joint is a difference
    turn = angle_between(wr, gr)
    turn = np.where(np.isfinite(turn), turn, np.inf)
    out.worst_position = _worst(move, names)
    out.worst_angle = _worst(turn, names)
    pos_over, ang_over = move > out.position_tolerance, turn > angle_tolerance
    out.positions_over, out.angles_over = int(pos_over.sum()), int(ang_over.sum())
    for t, j in np.argwhere(pos_over | ang_over)[:5]:
        out.first_over.append(f"{names[j]} at tick {t}: moved {move[t, j]:.3g}, turned {turn[t, j]:.3g} rad")
    return out


def _worst(values: np.ndarray, names: list[str]) -> tuple[float, str, int]:
    t, j = np.unravel_index(int(np.argmax(values)), values.shape)
    return float(values[t, j]), names[j], int(t)
