"""The swing plane of a transfer: chain bases from the bodies' own axes instead of the view.

A chain's motion is stored and applied in a basis (:func:`systems.retarget.chains.chain_basis`):
by default z along the chain's first bone and y normal to the view, so a source bone that
swings about the performer's left–right axis drives a target bone about whichever axis that
basis maps it to. When the target's first bone points another way than the source's (a
quadruped's hind leg that starts at the hip and slants back, a creature sketched facing
another way than the performer), the fore-aft swing of a walk's leg lands on another axis and
the leg swings sideways.

With ``swing="body"`` both chains use their body's frame, columns (left, up, forward):

- the source's: up is the view's up, forward the direction towards the camera (the performer
  faces the view, the same assumption as matching's mirror) with the vertical part removed,
  left = up × forward;
- the target's: left is the normal of the character's vertical symmetry plane
  (:func:`systems.modeling.symmetry.symmetry_planes` on its rest skin, or its joints), the
  narrowest if it has several; without one, the horizontal direction in which its joints
  spread least (a quadruped is longer than wide). Forward = left × up turned to agree with the
  source's forward (a character sideways on to the performer, where that is undecided, faces
  the way a turn of +90° about up takes the source's forward).

Each target bone then turns by the same rotation, about the same body axes, as the source
bone at its place on the chain: a thigh that swings forward about the performer's left–right
axis swings the target's leg forward about the character's own left–right axis, whatever way
the leg's first bone points, so the foot's path stays in the character's sagittal plane.
``swing="auto"`` takes the body frame for a chain where the view basis would move that axis
more than ``AUTO_DEGREES`` away from the character's left–right axis, and the view basis
elsewhere.
"""
from __future__ import annotations

import numpy as np

from animesh.systems.fk import forward_kinematics
from animesh.systems.modeling.symmetry import mesh_spacing, symmetry_planes

SWINGS = ("view", "body", "auto")
AUTO_DEGREES = 45.0


def _unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def frame_from(left, up) -> np.ndarray:
    """(3, 3) basis with columns left, up, forward = left × up: a proper rotation."""
    up = _unit(up)
    left = np.asarray(left, np.float64)
    left = _unit(left - np.dot(left, up) * up)
    return np.stack([left, up, np.cross(left, up)], axis=1)


def source_frame(view, up) -> np.ndarray:
    """The performer's body frame (3, 3): facing the camera of ``view``."""
    up = _unit(up)
    fwd = -_unit(view)
    fwd = fwd - np.dot(fwd, up) * up
    if np.linalg.norm(fwd) < 1e-6:
        raise ValueError("the view looks along the up axis: the performer's forward is undefined")
    return frame_from(np.cross(up, _unit(fwd)), up)


def character_left(points, up, vertices=None, triangles=None) -> np.ndarray:
    """The character's left–right axis (3,) (sign not decided) from its rest points (N, 3):
    the normal of its vertical symmetry plane, else its narrowest horizontal direction."""
    up = _unit(up)
    p = np.asarray(points, np.float64).reshape(-1, 3)
    spacing = mesh_spacing(vertices, triangles) if vertices is not None and triangles is not None else 0.0
    horiz = p - np.outer(p @ up, up)
    horiz = horiz - horiz.mean(axis=0)

    def spread(n):
        return float(np.ptp(horiz @ n))

    planes = [np.asarray(f.normal) for f in symmetry_planes(p, sampling=1.5 * spacing)
              if abs(float(np.dot(f.normal, up))) < 0.5]
    if planes:
        return _unit(min(planes, key=spread))
    _, _, vt = np.linalg.svd(horiz, full_matrices=False)
    cands = [v for v in vt if abs(float(np.dot(v, up))) < 0.5]
    return _unit(min(cands, key=spread)) if cands else _unit(np.cross(up, [0.0, 0.0, 1.0]))


def target_frame(points, source, vertices=None, triangles=None) -> np.ndarray:
    """The character's body frame (3, 3), forward turned to agree with the source frame's."""
    src = np.asarray(source, np.float64)
    up, fwd_s = src[:, 1], src[:, 2]
    frame = frame_from(character_left(points, up, vertices, triangles), up)
    c = float(np.dot(frame[:, 2], fwd_s))
    if c < -1e-6 or (abs(c) <= 1e-6 and np.dot(np.cross(fwd_s, frame[:, 2]), up) < 0):
        frame[:, 0], frame[:, 2] = -frame[:, 0], -frame[:, 2]
    return frame


def character_frame(character, source) -> np.ndarray:
    """:func:`target_frame` of a character's rest skin (or its rest joints)."""
    skin = character.skin
    if skin is not None and skin.vertex_count:
        return target_frame(skin.rest_vertices, source, skin.rest_vertices, skin.triangles)
    return target_frame(forward_kinematics(character.skeleton, character.modeling)[0], source)


def keeps_swing(source_basis, target_basis, source_body, target_body) -> bool:
    """Whether a view-basis transfer (rotations carried by target · source⁻¹) maps the source's
    left–right axis within AUTO_DEGREES of the target's (either sign)."""
    m = np.asarray(target_basis) @ np.asarray(source_basis).T
    c = abs(float(np.dot(m @ np.asarray(source_body)[:, 0], np.asarray(target_body)[:, 0])))
    return c >= np.cos(np.radians(AUTO_DEGREES))
