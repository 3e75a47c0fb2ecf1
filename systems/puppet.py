"""The per-tick systems of a puppet, over the tables of :mod:`systems.layout` (DESIGN §2).

The simulation runs in the ``fixed`` stage, once per tick of the fixed clock:
``ingest`` (drain sources into their links' live tracks) → ``timeline`` (advance the playhead,
systems.takes) → ``record`` (append what the recorded chains show, systems.takes) →
``retarget`` (every character's takes at the playhead, then the live links at the engine time,
into ``joints.animation``) → ``fk`` (one kernel call for all characters; this tick's pose moves
to ``prev_*``). Once per frame: ``interpolate`` blends the last two ticks by the clock's
``alpha`` into ``display_*``, ``skin`` poses every skin from the display pose, ``latency``
records device timestamp → posed skin.

A :class:`Link` is a source driving a character: live source chains (systems.retarget.live)
bound to target chains; it lives as the ``link`` object of the source entity.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from animesh.components import quat
from animesh.components.binding import ChainBinding, empty_bindings
from animesh.engine.clock import DEFAULT_DT, FixedClock, Loop
from animesh.engine.errors import UserError
from animesh.engine.jit import use_parallel
from animesh.engine.schedule import Schedule
from animesh.engine.telemetry import Telemetry
from animesh.engine.world import World
from animesh.systems.capture import CAPTURE, Capture
from animesh.systems.fk import forward_kinematics
from animesh.systems.kernels.fk import blend_poses_kernel, fk_kernel, skin_matrices_kernel
from animesh.systems.kernels.resampled import sample_nodes_kernel
from animesh.systems.layout import define_tables
from animesh.systems.retarget.chains import DEFAULT_UP, DEFAULT_VIEW, chain_basis, chain_params
from animesh.systems.retarget.joints import is_joint_pair
from animesh.systems.retarget.live import LiveChain, LiveLibrary, LiveRows, source_world_pose
from animesh.systems.retarget.root_motion import KEY as ROOT_MOTION
from animesh.systems.retarget.root_motion import LiveRootMotion, TravelGlide, source_mover, travel_at
from animesh.systems.retarget.symmetry import symmetric_copies
from animesh.systems.skinning import RUNS_PARALLEL_THRESHOLD, compact_layout, skin_compact
from animesh.systems.takes import Timeline, record, timeline

TIMELINE = "timeline"
CPU_SKIN = "cpu_skin"  # resource: False when the display skins on the GPU (see skin)


@dataclass
class Link:
    """A source driving a character: ``chains`` (source side, one LiveChain each) bound to
    ``targets`` (target joint names root→tip); ``bound`` the ChainBinding of each (target basis
    and per-bone frames fixed when bound); ``rows`` their binding rows for the sampling kernel;
    ``view``, ``up``, ``flip_y`` the camera the bases were made with."""

    source: int
    character: int
    chains: list[LiveChain]
    targets: list[list[str]]
    library: LiveLibrary
    bound: list[ChainBinding] = field(default_factory=list)
    rows: LiveRows = field(default_factory=lambda: LiveRows(empty_bindings(0)))
    view: np.ndarray = field(default_factory=lambda: DEFAULT_VIEW.copy())
    up: np.ndarray = field(default_factory=lambda: DEFAULT_UP.copy())
    flip_y: bool = False
    # Symmetric copies (systems.retarget.symmetry): (live chain k, target joints, basis rotation
    # (3, 3), time offset) — each follows chain k's motion in its own frame.
    copies: list = field(default_factory=list)
    copy_bound: list = field(default_factory=list)  # per copy its ChainBinding (None: not bound)
    root_motion: LiveRootMotion | None = None  # the source root's travel moves the target
    consumed: int = 0   # frames that reached the live tracks
    rejected: int = 0   # frames of the source refused by ingest (systems.capture.Capture.rejected)
    pending_latency: list = field(default_factory=list)  # arrivals (time.monotonic) not yet posed

    @property
    def bindings(self) -> np.ndarray:
        return self.rows.rows


def link_source(world, source_entity: int, character_entity: int, source, pairs, view=DEFAULT_VIEW,
                up=DEFAULT_UP, flip_y=False, rest: str = "auto") -> Link:
    """Bind ``pairs`` of (source chain names, target chain names) as the live link of the
    source entity (replacing any link it had). ``rest="auto"``: the source's rest pose is its
    zero-rotation pose for rotation sources (a BVH's OFFSETs), its first frame for position
    sources (the pose the performer holds when recording starts); ``"first"``: the first frame
    for every source."""
    world.apply_commands()
    character = world.get("character", character_entity)
    if character is None:
        raise UserError(f"entity {character_entity} holds no character")
    if any(is_joint_pair(p) for p in pairs):
        raise UserError("joint-by-joint transfer (namesake joints) works for recorded streams (replay, retarget, "
                        "export); a live link binds chains: give them (--bind, a session's bind)")
    topo = source.topology
    sk = topo.skeleton
    view = topo.forward if view is None else np.asarray(view, np.float64)
    up = topo.up if up is None else np.asarray(up, np.float64)
    chains = [LiveChain(sk, src, topo.kind, view, up, flip_y=flip_y) for src, _ in pairs]
    if topo.kind == "rotations" and rest == "auto":
        rest_pose = forward_kinematics(sk)
        for c in chains:
            c.set_rest(*rest_pose)
    link = Link(source_entity, character_entity, chains, [list(t) for _, t in pairs],
                LiveLibrary([len(src) for src, _ in pairs]), view=view, up=up, flip_y=flip_y)
    for k, c in enumerate(chains):
        link.library.set_params(k, c.params if c.rest_pos is not None else np.linspace(0, 1, len(c.names)))
    bind_link_targets(link, character)
    world.objects.setdefault("link", {})[source_entity] = link
    return link


def link_root_motion(world, link: Link, character, source, mode: str | None, start=None) -> dict | None:
    """Let the source root's travel move the link's character (``mode`` scale, copy, or None
    for replay's default for chains, scale; off: none). The roots start back at rest, or, with
    ``start`` (3,), that travel away from it (where another link left the character). Returns
    the setting a project stores, or None."""
    joints = world.table("joints")
    roots = np.asarray(character.skeleton.roots(), np.int64)
    at = 0.0 if start is None or mode == "off" else np.asarray(start, np.float64)
    joints.columns["offset"][joints.rows(link.character).start + roots] = character.skeleton.offset[roots] + at
    mode = "scale" if mode is None else mode
    if mode == "off":
        link.root_motion = None
        return None
    clip = getattr(source, "clip", None)
    mover = source_mover(clip) if clip is not None else None
    link.root_motion = LiveRootMotion(mode, source.topology.skeleton, character, mover, start)
    return link.root_motion.setting()


def follow_symmetric_live(link: Link, character, part: str, phase: float = 0.0, kind: str = "auto") -> list[str]:
    """The chains symmetric to the live chain through joint ``part`` follow it, copy k
    ``k × phase`` seconds behind (:mod:`systems.retarget.symmetry`); replaces that chain's
    earlier copies. Returns the copies' names (root..tip)."""
    hit = [k for k, t in enumerate(link.targets) if part in t]
    if not hit:
        raise UserError(f"symmetry: no live chain runs through {part!r}")
    k = hit[0]
    link.copies = [c for c in link.copies if c[0] != k]
    used = [n for t in link.targets for n in t] + [n for c in link.copies for n in c[1]]
    found = symmetric_copies(character, link.targets[k], kind=kind, exclude=used)
    link.copies += [(k, list(c.joints), c.basis_rotation, -i * float(phase)) for i, c in enumerate(found, start=1)]
    bind_link_targets(link, character)
    return [f"{c.joints[0]}..{c.joints[-1]}" for c in found]


def bind_link_targets(link: Link, character) -> list[str]:
    """(Re)make the target side of ``link`` on ``character`` from its current modeling pose:
    after an edit the joints are found again by name. A target chain the edit broke is dropped
    with the live chain that drove it; returns one line per dropped chain."""
    sk = character.skeleton
    pos, rot = forward_kinematics(sk, character.modeling)
    rows, bound, dropped = [], [], []
    keep = []
    copy_bound = [None] * len(link.copies)
    for k, tgt in enumerate(link.targets):
        if not tgt:  # released or dropped before
            continue
        try:
            idx = sk.chain(tgt)
            basis, _ = chain_basis(pos[idx], link.view, link.up, link.flip_y)
        except (KeyError, ValueError) as e:
            dropped.append(f"{tgt[0]}..{tgt[-1]}: {e.args[0] if e.args else e}")
            continue
        keep.append(k)
        b = quat.from_matrix(basis)
        frames = quat.multiply(quat.conjugate(b)[None], rot[idx[:-1]])
        u = chain_params(pos[idx])
        r = empty_bindings(len(idx) - 1)
        r["joint"], r["track"], r["chain_id"] = idx[:-1], k, k
        r["u0"], r["u1"] = u[:-1], u[1:]
        r["frame"] = frames
        rows.append(r)
        bound.append(ChainBinding(chain_id=k, track=k, target_joints=list(tgt), params=u, basis=basis,
                                  frames=frames, source_joints=list(link.chains[k].names)))
        for n, (track, joints, turn, offset) in enumerate(link.copies):
            if track != k:
                continue
            try:
                ci = sk.chain(joints)
            except (KeyError, ValueError) as e:
                dropped.append(f"{joints[0]}..{joints[-1]}: {e.args[0] if e.args else e}")
                continue
            cb = quat.from_matrix(np.asarray(turn) @ basis)
            c = empty_bindings(len(ci) - 1)
            c["joint"], c["track"], c["chain_id"] = ci[:-1], k, len(link.targets) + len(rows)
            c["u0"], c["u1"], c["time_offset"] = u[:-1], u[1:], offset
            c["frame"] = quat.multiply(quat.conjugate(cb)[None], rot[ci[:-1]])
            rows.append(c)
            copy_bound[n] = ChainBinding(chain_id=int(c["chain_id"][0]), track=k, target_joints=list(joints),
                                         params=u, basis=np.asarray(turn) @ basis, frames=c["frame"].copy(),
                                         source_joints=list(link.chains[k].names))
    if dropped:
        # Keep the surviving chains' tracks where they are: rows refer to tracks by index.
        link.targets = [link.targets[k] if k in keep else [] for k in range(len(link.targets))]
    link.rows = LiveRows(np.concatenate(rows) if rows else empty_bindings(0))
    link.bound = bound
    link.copy_bound = copy_bound
    return dropped


def ingest(world) -> None:
    """Drain every source up to this tick. Each frame's engine time is mapped here, once, by
    the source's clock (systems.capture.SourceClock); its newest frame and world pose are kept
    in the World (the ``capture`` resource: source entity → Capture, what matching reads); each valid frame becomes one row of
    each of its link's live tracks."""
    tel = world.resource("telemetry")
    clock = world.resource("clock")
    # A frame stamped within a millionth of a step of the tick belongs to it.
    now = clock.time + 1e-6 * clock.dt
    captures = world.resource(CAPTURE)
    sources = world.each("source")
    if captures is None or len(captures) > len(sources):
        alive = {e for e, _ in sources}
        captures = {e: c for e, c in (captures or {}).items() if e in alive}
        world.insert_resource(CAPTURE, captures)
    for e, source in sources:
        polled_at = time.monotonic()
        frames = source.poll(now)
        cap = captures.get(e)
        if cap is None:
            cap = captures[e] = Capture()
        if not frames:
            continue
        link = world.get("link", e)
        relation = None
        if cap.clock.offset is None and not np.isfinite(frames[-1].t_arrival):
            # A recording plays from the engine time its first poll ran at (0 for one started
            # with the engine): the newest frame due by then is "now" (a recording also sends
            # the frame after it ahead, ``ahead``, so ticks between frames interpolate).
            due = frames[max(len(frames) - 1 - int(getattr(source, "ahead", 0)), 0)]
            if np.isfinite(due.t_device):
                cap.clock.anchor(due.t_device, clock.time)
        for fr in frames:
            if np.isfinite(fr.t_arrival):
                if relation is None:
                    relation = clock.frame_end - getattr(source, "arrival_clock", time.monotonic)()
                t, shift = cap.clock.map(fr.t_device, fr.t_arrival + relation, relation)
            else:
                t, shift = cap.clock.map(fr.t_device, clock.time)
            if shift and link is not None:
                link.library.shift(shift)
            if t is None:
                cap.rejected += 1
                continue
            wp, wr = source_world_pose(source.topology.skeleton, fr)
            finite = np.isfinite(wp).all(axis=1)
            if not finite.all() and (wr is not None or (fr.confidence is not None
                                                        and np.any(~finite & (np.asarray(fr.confidence) > 0)))):
                cap.rejected += 1  # NaN where the device claims to see the joint: garbage
                continue
            cap.keep(fr, wp, wr, t)
            if link is None:
                continue
            for k, chain in enumerate(link.chains):
                if not link.targets[k]:
                    continue
                if not finite[chain.idx].all():
                    continue  # a joint of this chain is absent in this frame: the chain holds
                if chain.rest_pos is None:
                    # The rest pose waits for a frame in which the whole chain is seen.
                    if fr.confidence is not None and np.any(fr.confidence[chain.idx] < 0.3):
                        continue
                    try:
                        chain.set_rest(wp, wr)
                    except ValueError:  # a zero-length chain: an absent limb
                        continue
                    link.library.set_params(k, chain.params)
                link.library.append(k, t, chain.rotations(wp, wr))
            if link.root_motion is not None:
                link.root_motion.update(wp, wr is not None)
            link.pending_latency.append(fr.t_arrival if np.isfinite(fr.t_arrival) else polled_at)
            link.consumed += 1
        if link is not None:
            link.rejected = cap.rejected
        if tel is not None and frames:
            tel.count("frames_ingested", len(frames))


TRAVELLED = "travelled"  # resource: the characters whose roots carried travel last tick
GLIDES = "travel_glides"  # resource: character entity -> TravelGlide of a travel let go


def carries_travel(character) -> bool:
    """Whether a character's own clip or unmuted takes move its roots."""
    return bool(character.meta.get(ROOT_MOTION)) or any(t.root is not None and not t.muted for t in character.takes)


def takes_travel(world, character_entity: int) -> np.ndarray:
    """(3,) the travel a character's own takes and clips give it at the playhead (zeros when
    they carry none): where it stands when no live link drives it."""
    ch = world.get("character", character_entity)
    if carries_travel(ch):
        return travel_at(ch, world.resource(TIMELINE).playhead_array)[0]
    return np.zeros(3)


def glide_home(world, character_entity: int, travel, seconds: float) -> None:
    """Let a character that a released link left at ``travel`` (3,) ease back to where its
    takes put it over ``seconds`` of engine time, instead of jumping there on the next tick."""
    now = float(world.resource(TIMELINE).engine_array[0])
    offset = np.asarray(travel, np.float64) - takes_travel(world, character_entity)
    glides = world.resource(GLIDES) or {}
    glides[character_entity] = TravelGlide(offset, now, seconds)
    world.insert_resource(GLIDES, glides)


def gliding_travel(world, character_entity: int) -> np.ndarray | None:
    """(3,) the travel shown now by a character easing home (:func:`glide_home`), else None:
    where a link that takes it over starts from."""
    glide = (world.resource(GLIDES) or {}).get(character_entity)
    offset = None if glide is None else glide.at(float(world.resource(TIMELINE).engine_array[0]))
    return None if offset is None else takes_travel(world, character_entity) + offset


def retarget(world) -> None:
    """Every character's own bindings (takes, retargeted clips) sampled at the playhead, then
    every live link's rows at the engine time composed on top, into ``joints.animation``.
    This is the one retarget path: replay and export sample the same rows over many times."""
    tl: Timeline = world.resource(TIMELINE)
    joints = world.table("joints")
    anim = joints.columns["animation"]
    b = world.table("bindings").columns
    bind_table = world.table("bindings")
    offsets = joints.columns["offset"]
    travel = {}  # character entity -> (3,) world travel its skeleton roots carry this tick
    live = set()  # characters a live link moves this tick
    for e, ch in world.each("character"):
        if carries_travel(ch):
            # a retargeted clip's stored travel and the takes' recorded travel, as replay and
            # export sample them
            travel[e] = travel_at(ch, tl.playhead_array)[0]
        rows = joints.rows(e)
        out = anim[rows]
        out[:, :3] = 0.0
        out[:, 3] = 1.0
        br = bind_table.rows(e)
        pack = world.get("motion", e)
        if br.stop > br.start:
            times, t_start, t_end = pack.tracks.arrays[:3]
            sample_nodes_kernel(tl.playhead_array, b["joint"][br], b["node0"][br], b["node1"][br], b["track"][br],
                                b["frame"][br], b["time_offset"][br], times, t_start, t_end, pack.node_start,
                                pack.node_q, out[None])
    for se, link in world.each("link"):
        if not len(link.rows):
            continue  # nothing bound live: neither rotations nor travel
        if link.library.count.max() > 0:
            rows = joints.rows(link.character)
            link.library.sample_into(link.rows, tl.engine_array, anim[rows][None])
        if link.root_motion is not None:
            # The performer drives the root: live travel replaces the takes' (a take being
            # recorded keeps this, so it replays what was shown).
            travel[link.character] = link.root_motion.travel
            live.add(link.character)
    glides = world.resource(GLIDES)
    for e, glide in list((glides or {}).items()):
        offset = None if e in live else glide.at(float(tl.engine_array[0]))
        if offset is None:  # home, or driven live again
            del glides[e]
        else:
            travel[e] = travel.get(e, 0.0) + offset
    # The skeleton roots carry the travel: the whole character moves, rotations untouched. A
    # character that travelled last tick and does not now goes back to rest (a released link's
    # travel or a muted take's does not linger); one that never travels is not written.
    moved = world.resource(TRAVELLED) or set()
    for e in moved | set(travel):
        ch = world.get("character", e)
        if ch is None:
            continue
        start = joints.rows(e).start
        roots = np.nonzero(ch.skeleton.parent < 0)[0]
        offsets[start + roots] = ch.skeleton.offset[roots] + travel[e] if e in travel else ch.skeleton.offset[roots]
    world.insert_resource(TRAVELLED, set(travel))


def _global_parents(table) -> np.ndarray:
    """Parent row indices across all characters, cached until the table's rows change."""
    cached = getattr(table, "_global_parents", None)
    if cached is not None and cached[0] is table.offsets:
        return cached[1]
    base = np.repeat(table.offsets[:-1], np.diff(table.offsets))
    local = table.columns["parent"]
    gp = np.where(local >= 0, local + base, -1).astype(np.int32)
    table._global_parents = (table.offsets, gp)
    return gp


def fk(world) -> None:
    """Forward kinematics of every character's joints in one kernel call; the pose it replaces
    becomes ``prev_*`` (what the interpolate system blends from)."""
    table = world.table("joints")
    c = table.columns
    c["prev_pos"][:] = c["world_pos"]
    c["prev_rot"][:] = c["world_rot"]
    fk_kernel(_global_parents(table), c["offset"][None], c["rest_rotation"], c["modeling"], c["animation"][None],
              c["world_pos"][None], c["world_rot"][None])
    fresh = c["fresh"]
    if fresh.any():
        # Joints stored since the last tick have no earlier pose of their own: the display
        # starts from this one instead of blending from the rest pose.
        c["prev_pos"][fresh] = c["world_pos"][fresh]
        c["prev_rot"][fresh] = c["world_rot"][fresh]
        fresh[:] = False


def interpolate(world) -> None:
    """The display pose: ``alpha`` of the way from the previous tick's pose to this tick's."""
    c = world.table("joints").columns
    blend_poses_kernel(c["prev_pos"], c["prev_rot"], c["world_pos"], c["world_rot"], world.resource("clock").alpha,
                       c["display_pos"], c["display_rot"])


def skin(world) -> None:
    """Every skin posed by its character's display pose (LBS, four influences, the compact
    layout of systems.layout). Joint indices were checked when the character was stored, so
    the kernels run without a scan, and nothing here allocates per vertex.

    With the ``cpu_skin`` resource False (a window that skins on the GPU:
    Renderer.render_skinned) only the joints' skinning matrices are made; ``vertices.out``
    then keeps its last pose until it is True again."""
    on_cpu = world.resource(CPU_SKIN, True)
    joints = world.table("joints")
    verts = world.table("vertices")
    jc, vc = joints.columns, verts.columns
    for e, _ in world.each("character"):
        vr = verts.rows(e)
        if vr.stop == vr.start:
            continue
        jr = joints.rows(e)
        mats = jc["skin_matrix"][jr]
        skin_matrices_kernel(jc["display_pos"][jr], jc["display_rot"][jr], jc["inverse_bind"][jr], mats)
        if not on_cpu:
            continue
        skin_compact(vc["rest"][vr], vc["weights"][vr], vc["joints"][vr], vc["mesh_index"][vr],
                     world.get("skin_runs", e), mats, vc["out"][vr],
                     use_parallel(vr.stop - vr.start, RUNS_PARALLEL_THRESHOLD))


def latency(world) -> None:
    tel = world.resource("telemetry")
    now = time.monotonic()
    for e, link in world.each("link"):
        for t_engine in link.pending_latency:
            tel.record_latency(now - t_engine)
        link.pending_latency.clear()


def puppet_schedule(with_skin: bool = True) -> Schedule:
    """The puppet's systems with what each reads and writes (tables, ``table.column``,
    resources and object kinds; a test runs them on a World that records every access)."""
    s = Schedule()
    s.add(ingest, "fixed", reads=("source", "link", "clock", "telemetry"), writes=("link", CAPTURE))
    s.add(timeline, "fixed", reads=("clock", TIMELINE, "character"), writes=(TIMELINE,))
    s.add(record, "fixed", after=("ingest", "timeline"), reads=(TIMELINE, "link", "clock"), writes=(TIMELINE,))
    # record keeps what the live tracks showed at this tick; retarget then poses from them.
    s.add(retarget, "fixed", after=("ingest", "timeline", "record"),
          reads=(TIMELINE, "character", "motion", "bindings", "joints", "link"),
          writes=("joints.animation", "joints.offset", TRAVELLED, GLIDES))
    s.add(fk, "fixed", after=("retarget",), reads=("joints",),
          writes=("joints.world_pos", "joints.world_rot", "joints.prev_pos", "joints.prev_rot", "joints.fresh"))
    s.add(interpolate, "interpolate", reads=("joints", "clock"), writes=("joints.display_pos", "joints.display_rot"))
    if with_skin:
        s.add(skin, "skin", reads=("character", "joints", "vertices", "skin_runs", CPU_SKIN),
              writes=("joints.skin_matrix", "vertices.out"))
        s.add(latency, "skin", after=("skin",), reads=("link", "telemetry"), writes=("link",))
    else:
        s.add(latency, "skin", reads=("link", "telemetry"), writes=("link",))
    return s


def frame_kernels(characters=(), sources=(), skin: bool = True, cpu_skin: bool = True) -> list[str]:
    """Names of the kernels (engine.jit) a frame of the puppet schedule calls for these
    characters (components Character) driven by these sources (anything with a
    ``topology.kind``), so a command can prepare exactly those before its first frame.
    ``skin``: the schedule has the skin stage; ``cpu_skin``: the ``cpu_skin`` resource (False:
    matrices only, the display skins on the GPU)."""
    names = ["fk_kernel", "blend_poses_kernel"]
    if any(ch.chains for ch in characters):
        names += ["resample_nodes_kernel", "sample_nodes_kernel"]
    if sources:
        names.append("sample_bindings_kernel")
    if any(getattr(getattr(s, "topology", None), "kind", "") == "rotations" for s in sources):
        names.append("chain_rotations_kernel")
    if skin:
        counts = [ch.skin.vertex_count for ch in characters if ch.skin is not None]
        if counts:
            names.append("skin_matrices_kernel")
        if cpu_skin:
            for ch in characters:
                if ch.skin is not None and ch.skin.vertex_count:
                    name = compact_layout(ch.skin).runs.kernel_name
                    if use_parallel(ch.skin.vertex_count, RUNS_PARALLEL_THRESHOLD):
                        name = name.replace("_kernel", "_parallel_kernel")
                    if name not in names:
                        names.append(name)
    return names


def make_world(dt: float = DEFAULT_DT, with_skin: bool = True, schedule: Schedule | None = None):
    """A World with the character tables, telemetry and a timeline, and the Loop that runs the
    puppet schedule (or ``schedule``) on it: ``(world, loop)``."""
    world = World()
    define_tables(world)
    tel = Telemetry()
    world.insert_resource("telemetry", tel)
    world.insert_resource(TIMELINE, Timeline(dt=dt))
    sched = schedule or puppet_schedule(with_skin=with_skin)
    sched.telemetry = tel
    return world, Loop(world, sched, FixedClock(dt=dt))
