"""Skin: a mesh bound to a skeleton with up to four influences per vertex."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Skin:
    """rest_vertices, rest_normals : (V, 3) float32 in the skeleton's bind space;
    triangles : (T, 3) int32; joints : (V, 4) uint16; weights : (V, 4) float32 summing to 1;
    inverse_bind : (J, 4, 4) float64 (inverse of each joint's world matrix at bind time);
    vertices, normals : (V, 3) float32 outputs of skinning;
    colors : (V, 3) float32 in [0, 1] or None.
    ``joints`` is read-only: a changed binding is a new Skin (skinning checks indices once)."""

    rest_vertices: np.ndarray
    rest_normals: np.ndarray
    triangles: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    inverse_bind: np.ndarray
    vertices: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    name: str = ""

    def __post_init__(self) -> None:
        self.rest_vertices = np.ascontiguousarray(self.rest_vertices, dtype=np.float32)
        self.rest_normals = np.ascontiguousarray(self.rest_normals, dtype=np.float32)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int32)
        self.joints = np.ascontiguousarray(self.joints, dtype=np.uint16)
        self.weights = np.ascontiguousarray(self.weights, dtype=np.float32)
        self.inverse_bind = np.ascontiguousarray(self.inverse_bind, dtype=np.float64)
        v = len(self.rest_vertices)
        if self.vertices is None:
            self.vertices = self.rest_vertices.copy()
        if self.normals is None:
            self.normals = self.rest_normals.copy()
        for nm, a, shape in (("rest_normals", self.rest_normals, (v, 3)), ("joints", self.joints, (v, 4)),
                             ("weights", self.weights, (v, 4))):
            if a.shape != shape:
                raise ValueError(f"skin {nm} has shape {a.shape}, expected {shape}")
        if self.triangles.size and (self.triangles.min() < 0 or self.triangles.max() >= v):
            raise ValueError("skin triangle index out of range")
        # The binding never changes in place (edits make a new Skin), so skinning checks the
        # joint indices once per skin instead of every tick.
        if self.joints.flags.writeable:
            self.joints = self.joints.copy()  # never freeze an array the caller still holds
            self.joints.setflags(write=False)

    @property
    def vertex_count(self) -> int:
        return len(self.rest_vertices)
