"""A character's own motion (takes, retargeted clips, after every edit) sampled and written as
GLB or BVH: what ``animesh export PROJECT`` and a session's ``export`` write."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from animesh.app.argtypes import MAX_POSE_SAMPLES, check_budget
from animesh.app.replay import motion_duration
from animesh.components import quat
from animesh.engine.errors import UserError
from animesh.engine.limits import MAX_EXPORT_KEYS
from animesh.scenes.gltf_export import SampledPoses, export_bvh, export_glb, steps_in
from animesh.systems.fk import forward_kinematics, local_rotations
from animesh.systems.retarget.chains import animation_at
from animesh.systems.retarget.feet import plant_feet
from animesh.systems.retarget.root_motion import root_translations


def export_times(duration: float, fps: float) -> np.ndarray:
    """Key times 0, 1/fps, … up to ``duration``, which is kept as the last key."""
    if not np.isfinite(fps) or fps <= 0:
        raise UserError(f"--fps must be a positive number, got {fps}")
    if not np.isfinite(duration) or duration < 0:
        raise UserError(f"--duration must be a finite number ≥ 0, got {duration}")
    n = steps_in(duration, fps) + 1
    if n > MAX_EXPORT_KEYS:
        raise UserError(f"{duration:g} s at {fps:g} fps is {n} keys, more than {MAX_EXPORT_KEYS}: lower --fps or --duration")
    times = np.arange(n) / fps
    times[-1] = min(times[-1], duration)  # a key counted by the tolerance is the end itself
    if duration - times[-1] > 1e-3 / fps:
        times = np.append(times, duration)
    return times


def sample_character(character, times: np.ndarray) -> SampledPoses:
    """Full local rotations (rest · modeling · animation) and translations of ``character``
    driven by its own bindings at ``times`` (T,): the retarget path the World samples each tick
    (systems.retarget.chains.animation_at), its roots carrying its root motion
    (systems.retarget.root_motion)."""
    sk = character.skeleton
    check_budget(len(times), sk.joint_count, MAX_POSE_SAMPLES, "keys × joints of the export",
                 "a shorter --duration or a lower --fps")
    base = quat.multiply(sk.rest_rotation, character.modeling)
    anim = np.asarray(animation_at(character, np.asarray(times, np.float64))).reshape(len(times), sk.joint_count, 4)
    trans = root_translations(character, times)
    if trans is None:
        trans = np.broadcast_to(sk.offset, (len(times),) + sk.offset.shape).copy()
    return SampledPoses(times, quat.multiply(base[None], anim), trans)


def plant_sampled(character, clip, poses: SampledPoses) -> tuple[SampledPoses, list[str]]:
    """``poses`` with the character's feet held still during ``clip``'s foot contacts
    (``systems.retarget.feet``, as ``replay --feet``), written back as local rotations: each
    joint's world rotation after the pass under its parent's. Returns the new poses and the
    names of the ankles held."""
    sk = character.skeleton
    base = quat.multiply(sk.rest_rotation, character.modeling)
    anim = quat.multiply(quat.conjugate(base)[None], poses.local_rotations)
    wp, wr = forward_kinematics(sk, character.modeling, anim, poses.local_translations)
    _, wr, planted = plant_feet(sk, clip, poses.times, wp, wr)
    return SampledPoses(poses.times, local_rotations(sk.parent, wr), poses.local_translations), planted


def export_character(path, character, fps: float = 30.0, duration: float | None = None,
                     channel_order: str = "ZXY", name: str = "animesh") -> dict:
    """Write ``character`` with its own motion, from 0 to ``duration`` (default: where its
    motion ends) at ``fps``, to ``path`` (.glb or .bvh). Returns the writer's summary."""
    out = Path(path)
    kind = out.suffix.lower()
    if kind not in (".glb", ".bvh"):
        raise UserError(f"{path}: the output must end in .glb or .bvh")
    d = motion_duration(character) if duration is None else float(duration)
    poses = sample_character(character, export_times(d, fps)) if character.chains else None
    if kind == ".glb":
        return export_glb(out, character, poses, fps=fps, name=name)
    return export_bvh(out, character, poses, fps=fps, channel_order=channel_order)
