"""Headless, deterministic replay of a stream onto a target.

Two paths give the same poses: ``replay_batch`` samples every tick in one kernel call (the
``animesh replay`` default: as fast as the CPU goes), ``replay_loop`` runs the engine loop tick by
tick with the stream as a live source (ingest → live tracks → retarget → FK), as the demo and
live devices do. A test holds them equal."""
from __future__ import annotations

import hashlib
import os
import time

import numpy as np

from animesh.app.argtypes import MAX_POSE_SAMPLES, check_budget
from animesh.devices.clip_source import ClipSource
from animesh.devices.joint_sets import arm_chains
from animesh.engine.clock import DEFAULT_DT
from animesh.engine.errors import UserError
from animesh.engine.fileio import atomic_write
from animesh.engine.telemetry import Telemetry
from animesh.scenes.loaders import check_chain
from animesh.scenes.gltf_export import steps_in
from animesh.systems.build import build_world as build
from animesh.systems.fk import forward_kinematics
from animesh.systems.retarget import chains as retarget
from animesh.systems.retarget.chains import first_seen
from animesh.systems.retarget.feet import plant_feet
from animesh.systems.retarget.joints import is_joint_pair, joint_map
from animesh.systems.retarget.root_motion import KEY as ROOT_MOTION
from animesh.systems.retarget.root_motion import attach_root_motion, shift_positions
from animesh.systems.retarget.symmetry import bind_symmetric


def resolve_pairs(character, clip, binds):
    """The (source chain, target chain) pairs: the given ``--bind`` ones or the scene's defaults.
    A target that already carries bound motion (a project) needs none: it replays its own."""
    pairs = list(binds) if binds else list(character.default_binds)
    if not pairs and character.chains and not binds:
        return []
    if not binds and clip.world_positions is None and not any(_has_chain(clip.skeleton, s) for s, _ in pairs):
        # The stream's joints are the target's by name (a Mixamo animation onto a Mixamo
        # character, a BVH onto its own skeleton): drive it joint by joint.
        same = joint_map(clip.skeleton, character.skeleton)
        if same:
            character.meta.setdefault("_notes", []).append(
                f"joint by joint: {len(same)} of the target's {character.skeleton.joint_count} joints have a "
                "namesake in the stream (rotations transferred relative to each rest pose)")
            return [([s], [t]) for s, t in same]
    if not binds and pairs and not all(_seen(clip, src) for src, _ in pairs):
        present = [(src, tgt) for src, tgt in pairs if _seen(clip, src)]
        if present:
            # A stream with some of the default joints drives what it has.
            skipped = [f"{s[0]}..{s[-1]}" for s, _ in pairs if not _seen(clip, s)]
            character.meta.setdefault("warnings", []).append(
                "the stream lacks (or never shows) " + ", ".join(skipped) + ": those default bindings are left out")
            pairs = present
        else:
            guessed = _arm_pairs(clip, pairs[:2])
            if guessed:
                # What the device never saw (a Leap hand out of view) drives nothing.
                absent = [s for s, _ in guessed if not _seen(clip, s)]
                pairs = [(s, t) for s, t in guessed if _seen(clip, s)] or guessed
                character.meta.setdefault("warnings", []).append(
                    "the stream lacks the scene's default source joints: its arm-like chains "
                    + " and ".join(f"{s[0]}..{s[-1]}" for s, _ in pairs)
                    + " drive the first default targets (give --bind to choose)"
                    + ("; " + ", ".join(f"{s[0]}..{s[-1]}" for s in absent) + " never seen, left out"
                       if absent and len(pairs) < len(guessed) else ""))
    if not pairs:
        raise UserError(f"target {character.name!r} has no default bindings: give --bind SRC=TGT")
    for src, tgt in pairs:
        try:
            check_chain(clip.skeleton, src, "source")
        except UserError as e:
            if binds:
                raise
            raise UserError(f"{e} (the stream's joints differ from the scene's default bindings: "
                            "give --bind SRC=TGT; `animesh inspect STREAM` lists them)") from None
        check_chain(character.skeleton, tgt, "target")
        if not _seen(clip, src):
            raise UserError(f"source chain {src[0]}..{src[-1]} is absent in every frame of the stream "
                            "(the device never saw it): bind another")
    return _present_pairs(character, clip, pairs, explicit=bool(binds))


def _rest_length(positions) -> float:
    """Length of a polyline (K+1, 3); NaN where a joint has no position."""
    return float(np.sum(np.linalg.norm(np.diff(positions, axis=0), axis=1)))


def _source_rest(clip, names) -> np.ndarray:
    """The source chain's rest positions: the first frame that shows it whole (a positions
    stream) or the zero-rotation pose."""
    idx = clip.skeleton.chain(names)
    if clip.world_positions is None:
        return forward_kinematics(clip.skeleton)[0][idx]
    return clip.world_positions[max(first_seen(clip.world_positions[:, idx]), 0), idx]


def _present_pairs(character, clip, pairs, explicit: bool):
    """``pairs`` without the chains that have no length at rest, where a chain basis cannot be
    made: a source chain whose joints coincide where it is first seen, or a target chain whose
    joints coincide. A default pair is left out with a warning; a pair the user gave, or none
    left at all, is a UserError. Joint-by-joint pairs (one joint each side) have no chain."""
    tgt_rest = forward_kinematics(character.skeleton, character.modeling)[0]
    kept, dropped = [], []
    for src, tgt in pairs:
        if is_joint_pair((src, tgt)):
            kept.append((src, tgt))
            continue
        for rest, names, side in ((_source_rest(clip, src), src, "source"),
                                  (tgt_rest[character.skeleton.chain(tgt)], tgt, "target")):
            if not _rest_length(rest) > 1e-9:
                why = f"{side} chain {names[0]}..{names[-1]} has no length at rest"
                if explicit:
                    raise UserError(f"--bind {','.join(src)}={','.join(tgt)}: {why}")
                dropped.append(why)
                break
        else:
            kept.append((src, tgt))
    if dropped:
        if not kept:
            raise UserError("; ".join(dropped) + ": nothing to bind (give --bind SRC=TGT)")
        character.meta.setdefault("warnings", []).extend(f"{w}: left unbound" for w in dropped)
    return kept


def _has_chain(skeleton, names) -> bool:
    try:
        skeleton.chain(names)
        return True
    except (KeyError, ValueError):
        return False


def _seen(clip, names) -> bool:
    """Whether the stream has the chain and, for a positions stream, shows it whole in a frame."""
    if not _has_chain(clip.skeleton, names):
        return False
    if clip.world_positions is None or is_joint_pair((names, names)):
        return True
    return first_seen(clip.world_positions[:, clip.skeleton.chain(names)]) >= 0


def _arm_pairs(clip, pairs):
    """The scene's first default target chains (the squid's tentacles) driven by the stream's
    own arm chains (Kinect, Leap, VMC, a rig...), for a stream whose joints are not those the
    defaults name."""
    found = arm_chains(clip.skeleton)
    if not found:
        return None
    left, right = found[0]
    return [(src, tgt) for src, (_, tgt) in zip([left, right], pairs)]


def motion_duration(character, clip=None) -> float:
    """How long there is motion to replay: the stream's duration, or the longest bound track's
    (its time offset taken into account) when the target carries its own motion."""
    if clip is not None:
        return clip.duration
    return character.motion_end()


def tick_times(clip, dt: float, duration: float | None = None, joints: int = 1) -> np.ndarray:
    """Tick times (T,) from 0 over the motion; UserError when T × ``joints`` poses would not fit
    the replay budget (every tick's pose is held in memory)."""
    d = clip.duration if duration is None else duration
    # A 30 fps file's rounded frame time puts its last frame just short of a tick: the tick
    # the rounding would drop is the one that shows the last frame.
    n = steps_in(d, 1.0 / dt) + 1
    check_budget(n, joints, MAX_POSE_SAMPLES, f"{d:g} s of motion at --dt {dt:g}: ticks × joints",
                 "a larger --dt or a shorter stream")
    # Ticks stay evenly spaced: the counted last one lies at most the rounding past the end
    # (``steps_in``) and shows the last frame.
    return np.arange(n) * dt


def save_poses(path: str, times, names, positions, rotations, option: str = "--out") -> None:
    """The npz layout of `animesh replay --out`: times (T,), joint_names (J,), world_positions
    (T, J, 3), world_rotations (T, J, 4) (x, y, z, w), written atomically."""
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UserError(f"{option} {path}: folder {d} does not exist")
    atomic_write(path, lambda fh: np.savez(fh, times=np.asarray(times), joint_names=np.array(list(names), dtype=str),
                                           world_positions=positions, world_rotations=rotations))


def poses_digest(times, names, positions, rotations) -> str:
    h = hashlib.sha256()
    for a in (np.ascontiguousarray(times, np.float64), np.ascontiguousarray(positions, np.float64),
              np.ascontiguousarray(rotations, np.float64)):
        h.update(a.tobytes())
    h.update("\0".join(names).encode())
    return h.hexdigest()


def replay_batch(character, clip, pairs, dt: float = DEFAULT_DT, view=None, up=None, flip_y: bool = False,
                 root_motion: str | None = None, symmetry: str | None = None, symmetry_phase: float = 0.0,
                 feet: bool = False, swing: str = "view"):
    """Bind ``pairs`` on ``character`` and pose every tick. Returns (result dict, telemetry).
    ``flip_y`` flips the y axis of every chain basis (DESIGN §4: the user's way to turn the
    transferred rotations the other way round the bone); ``root_motion`` off, scale, copy or
    None (the default for the pairs; ``systems.retarget.root_motion``); ``symmetry`` auto,
    rotation or mirror: the bound chains' symmetric copies follow (:func:`follow_symmetric`);
    ``feet``: the target's feet held still during the source's contacts (``systems.retarget.feet``);
    ``swing`` view, body or auto: the frame the chains' rotations are carried in
    (``systems.retarget.body_frame``)."""
    tel = Telemetry()
    view = retarget.DEFAULT_VIEW if view is None else view
    up = retarget.DEFAULT_UP if up is None else up
    t0 = time.perf_counter()
    if pairs:
        bound = retarget.bind_clip_chains(character, clip, pairs, view, up, flip_y=flip_y, swing=swing)
        if symmetry:
            follow_symmetric(character, bound, symmetry, symmetry_phase)
    use_root_motion(character, clip, pairs, root_motion)
    retarget.node_pack(character)  # the tracks resampled at the bound nodes: once, as a World stores a character
    tel.record("bind", time.perf_counter() - t0)
    times = tick_times(clip, dt, motion_duration(character, clip if pairs else None), character.skeleton.joint_count)
    t1 = time.perf_counter()
    anim = retarget.animation_at(character, times)
    t2 = time.perf_counter()
    wp, wr = forward_kinematics(character.skeleton, character.modeling, anim)
    wp = shift_positions(character, times, wp)
    if feet and clip is not None:
        wp, wr, planted = plant_feet(character.skeleton, clip, times, wp, wr)
        character.meta = dict(character.meta, _notes=list(character.meta.get("_notes", [])) + [
            f"feet: {', '.join(planted)} held during the source's contacts" if planted else
            "feet: no leg named LeftUpLeg, LeftLeg, LeftFoot (or Right…) on both sides: nothing planted"])
    t3 = time.perf_counter()
    n = max(len(times), 1)
    for _ in range(min(n, 4096)):  # per-tick figures, amortised over the batch
        tel.record("retarget", (t2 - t1) / n)
        tel.record("fk", (t3 - t2) / n)
    tel.count("ticks", len(times))
    tel.count("frames", clip.frame_count if clip is not None else 0)
    loop_seconds = t3 - t1
    return {"times": times, "joint_names": np.array(character.skeleton.names),
            "world_positions": wp, "world_rotations": wr, "loop_seconds": loop_seconds}, tel


def follow_symmetric(character, bound, kind: str = "auto", phase: float = 0.0) -> list:
    """Bind the symmetric copies of each chain in ``bound`` (ChainBindings; joint-by-joint ones
    have none) to its motion, copy k ``k × phase`` seconds behind; a note says which follow.
    Copies never take a joint another bound chain drives. Returns the new ChainBindings."""
    chains = [c for c in bound if len(c.target_joints) > 1 and len(c.params) > 1]
    used = [n for c in bound for n in c.target_joints]
    notes = list(character.meta.get("_notes", []))
    added = []
    for c in chains:
        new = bind_symmetric(character, c, phase, kind, exclude=used)
        used += [n for b in new for n in b.target_joints]
        added += new
        what = ", ".join(f"{b.target_joints[0]}..{b.target_joints[-1]}" for b in new) or "none"
        notes.append(f"symmetry: {len(new)} copies of {c.target_joints[0]}..{c.target_joints[-1]} follow it ({what})")
    if not chains:
        notes.append("symmetry: no bound chain to copy (joints driven by name have no symmetric copies)")
    character.meta = dict(character.meta, _notes=notes)
    return added


def use_root_motion(character, clip, pairs, mode: str | None) -> None:
    """Attach the clip's root motion for ``pairs`` (``systems.retarget.root_motion``); with no
    pairs the character keeps its own (a project's), unless ``mode`` is off. The note joins
    the character's notes."""
    if pairs:
        note = attach_root_motion(character, clip, pairs, mode)
        if note:
            character.meta = dict(character.meta, _notes=list(character.meta.get("_notes", [])) + [note])
    elif mode == "off":
        character.meta = {k: v for k, v in character.meta.items() if k != ROOT_MOTION}


def build_world(character, source, pairs, view=None, up=None, with_skin=True, dt=DEFAULT_DT, rest="auto"):
    """A World with one character driven by one source, and its Loop: ``(world, loop, entity)``
    (systems.build.build_world, the one builder)."""
    world, loop, ce, _ = build(character, source, pairs, dt=dt, with_skin=with_skin, view=view, up=up, rest=rest)
    return world, loop, ce


def replay_loop(character, clip, pairs, dt: float = DEFAULT_DT, root_motion: str | None = None):
    """The same replay through the engine loop, one tick per frame (the World moves the roots
    by the root motion stored with the character at its playhead, as :func:`replay_batch`
    shifts its poses)."""
    use_root_motion(character, clip, pairs, root_motion)
    source = ClipSource(clip, lookahead=True)
    world, loop, ce = build_world(character, source, pairs, with_skin=False, dt=dt)
    times = tick_times(clip, dt, joints=character.skeleton.joint_count)
    joints = world.table("joints")
    rows = joints.rows(ce)
    wp = np.empty((len(times), rows.stop - rows.start, 3))
    wr = np.empty((len(times), rows.stop - rows.start, 4))
    # Tick 0 is the pose at t = 0: run the loop once with no time step.
    loop.frame(0.0)
    wp[0], wr[0] = joints.columns["world_pos"][rows], joints.columns["world_rot"][rows]
    for i in range(1, len(times)):
        loop.frame(dt)
        wp[i], wr[i] = joints.columns["world_pos"][rows], joints.columns["world_rot"][rows]
    source.close()
    return {"times": times, "joint_names": np.array(character.skeleton.names),
            "world_positions": wp, "world_rotations": wr}, loop.schedule.telemetry
