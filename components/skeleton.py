"""Skeleton: joints in depth-first order with their rest transforms.

A joint's rotation turns every bone that leaves it, so the bone parent→child (named by the
child joint) is oriented by the parent's world rotation; this is the BVH and glTF convention.
Several roots are allowed: after a cut the skeleton is a forest, one *shape* per root.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from animesh.components import quat

# Runs of what BVH readers split names on (whitespace, braces, brackets, quotes, commas,
# semicolons, #) and of underscores: ``devices.bvh`` writes each run as one "_", and namesake
# matching (``systems.retarget.joints``) reads them as one "_".
NAME_SEPARATORS = re.compile(r"[\s{}\[\]\"',;#_]+")


@dataclass
class Skeleton:
    """names : J str; parent : (J,) int16, -1 for a root, parent[i] < i;
    offset : (J, 3) float64 rest translation in the parent's frame (a root's: in world);
    rest_rotation : (J, 4) float64 rest local rotation (x, y, z, w), identity for BVH;
    scale_hint : characteristic size in the skeleton's units (for tolerances and cameras)."""

    names: list[str]
    parent: np.ndarray
    offset: np.ndarray
    rest_rotation: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.names = [str(n) for n in self.names]
        self.parent = np.asarray(self.parent, dtype=np.int16)
        self.offset = np.asarray(self.offset, dtype=np.float64).reshape(-1, 3)
        if self.rest_rotation is None:
            self.rest_rotation = quat.identity(len(self.names))
        self.rest_rotation = np.asarray(self.rest_rotation, dtype=np.float64).reshape(-1, 4)
        self.validate()

    def validate(self) -> None:
        j = len(self.names)
        if self.parent.shape != (j,) or self.offset.shape != (j, 3) or self.rest_rotation.shape != (j, 4):
            raise ValueError(f"skeleton arrays disagree on the joint count {j}")
        if len(set(self.names)) != j:
            dup = sorted({n for n in self.names if self.names.count(n) > 1})
            raise ValueError(f"duplicate joint names: {', '.join(dup[:5])}")
        idx = np.arange(j)
        bad = (self.parent >= idx) | (self.parent < -1)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise ValueError(f"joint {self.names[i]!r} has parent {int(self.parent[i])}: joints must be in depth-first order")
        if not np.all(np.isfinite(self.offset)) or not np.all(np.isfinite(self.rest_rotation)):
            raise ValueError("skeleton has non-finite rest transforms")

    @property
    def joint_count(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no joint named {name!r}") from None

    def children(self, i: int) -> list[int]:
        return [int(c) for c in np.nonzero(self.parent == i)[0]]

    def roots(self) -> list[int]:
        return [int(r) for r in np.nonzero(self.parent < 0)[0]]

    def rest_world(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (J, 3) and rotations (J, 4) of the rest pose."""
        j = self.joint_count
        pos = np.zeros((j, 3))
        rot = np.zeros((j, 4))
        if np.all(self.rest_rotation[:, :3] == 0.0) and np.all(self.rest_rotation[:, 3] == 1.0):
            # identity rest rotations (BVH, sketched parts): rotating by one is exact, so the
            # same figures without the quaternion arithmetic (a sketch calls this per part)
            for i in range(j):
                p = self.parent[i]
                pos[i] = self.offset[i] if p < 0 else pos[p] + self.offset[i]
            rot[:, 3] = 1.0
            return pos, rot
        for i in range(j):
            p = self.parent[i]
            if p < 0:
                pos[i] = self.offset[i]
                rot[i] = self.rest_rotation[i]
            else:
                pos[i] = pos[p] + quat.rotate(rot[p], self.offset[i])
                rot[i] = quat.multiply(rot[p], self.rest_rotation[i])
        return pos, quat.normalize(rot)

    def size(self) -> float:
        """Diagonal of the rest pose's bounding box (at least 1e-9)."""
        pos, _ = self.rest_world()
        return float(max(np.linalg.norm(pos.max(0) - pos.min(0)), 1e-9))

    def chain(self, names: list[str]) -> np.ndarray:
        """Joint indices of a chain given root→tip; each joint must be the parent of the next."""
        idx = np.array([self.index(n) for n in names], dtype=np.int32)
        for a, b in zip(idx[:-1], idx[1:]):
            if self.parent[b] != a:
                raise ValueError(f"{self.names[a]!r} → {self.names[b]!r} is not a bone: a chain goes parent to child")
        if len(idx) < 2:
            raise ValueError("a chain needs at least two joints")
        return idx

    def subtree(self, root: int) -> np.ndarray:
        """Indices of ``root`` and all its descendants, in depth-first order."""
        inside = np.zeros(self.joint_count, dtype=bool)
        inside[root] = True
        for i in range(root + 1, self.joint_count):
            p = self.parent[i]
            if p >= 0 and inside[p]:
                inside[i] = True
        return np.nonzero(inside)[0]

    def copy(self) -> "Skeleton":
        return Skeleton(list(self.names), self.parent.copy(), self.offset.copy(), self.rest_rotation.copy())
