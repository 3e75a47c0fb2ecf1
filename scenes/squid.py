"""The built-in ``squid`` scene (the paper's Figure 9): a mantle, eight arms and two long
tentacles, one watertight procedural mesh with smooth skin weights.

Layout (metres, +Y up, about 1.5 m tall): the root joint ``mantle`` sits in the head at the
origin; ``mantle_1``, ``mantle_2``, ``mantle_tip`` run up the mantle. Ten appendages leave a
ring under the head, 36° apart around +Y: ``tentacle1`` at +X, ``tentacle0`` at −X and the arms
``arm0``…``arm7`` in between. Each appendage is a planar curve that leaves outward and droops
downward; the front arms (+Z, towards the default camera) hang steeper than the back ones, so
from the front no arm hides another. Two fin joints, ``fin_l`` (+X, the squid's left when it
faces the camera like a BVH performer) and ``fin_r`` (−X), hang from ``mantle_2`` and point
out to the tips of the arrow-head fins near the mantle's top; the fin skin follows them.

For matching (paper §4) this gives the skeleton two levels: at level 1 the fins (``mantle_2``
with ``fin_l``, ``fin_r`` and ``mantle_tip``) and the crown of arms and tentacles (``mantle``),
at level 2 the whole squid.

Default bindings: the performer's ``LeftArm`` chain drives ``tentacle0`` and ``RightArm`` drives
``tentacle1``. Seen from the front camera (looking along −Z, screen right = +X) a performer
facing the camera (BVH convention: facing +Z, left hand on +X) appears with the left hand on
screen right; the paper matches in screen space "similar to looking in a mirror", so the left
hand drives the tentacle on screen *left* (−X): a user raising the left hand sees the squid
raise the tentacle on the same side of the screen, as in a mirror.
"""
from __future__ import annotations

import numpy as np

from animesh.components import quat
from animesh.components.character import Character
from animesh.components.skeleton import Skeleton
from animesh.components.skin import Skin
from animesh.scenes import meshgen
from animesh.systems.modeling import skin_weights

ARM_JOINTS = 9          # 8 bones per arm, plus the bone from the mantle root
TENTACLE_JOINTS = 12    # 11 bones per tentacle
RING_RADIUS = 0.062     # where the appendages leave the head, around +Y
RING_Y = -0.105
HEAD_CENTRE_Y = -0.04
SCALE = 0.88            # the shapes below are drawn 1.7 m tall; the scene is 1.5 m
BASE_JOINT_S = 0.045    # arc length from the head's surface to each appendage's first joint

# Share of the vertex budget per part (before the union removes what ends up inside).
_SHARE = {"body": 0.22, "fin": 0.12, "eye": 0.015, "arm": 0.052, "tentacle": 0.135}
# The union drops the buried bases of the appendages and the inside of the fins and eyes;
# measured once, it scales the budget so the output lands near the requested count.
_UNION_KEEP = 0.93

# The root owns the head below it, down to the mouth between the arms: without this segment the
# bottom of the head is equidistant from all ten appendages and four of them win by a hair.
_HEAD_AXIS = (np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, HEAD_CENTRE_Y - 0.10, 0.0]]), np.array([0]))

# The fins: an ellipsoid in the XY plane, narrowed on top and widened below (an arrow head);
# drawn, like the rest, at 1/SCALE.
FIN_CENTRE = (0.0, 0.66, 0.0)
FIN_RADII = (0.2, 0.16, 0.022)
FIN_TAPER = 0.45
FIN_NAMES = ("fin_l", "fin_r")   # +X, -X
# Where a fin leaves the mantle, as a share of the way from the axis to the fin tip.
FIN_ROOT_SHARE = 0.6
FIN_SOFT = 0.1          # blend width of the fin segments (see _skin_weights)
FIN_BAND_Y = 0.42        # the body above this height may follow the fins

_BASE = np.array([0.88, 0.42, 0.33])
_SUCKER = np.array([1.0, 0.84, 0.76])
_EYE = np.array([0.07, 0.07, 0.10])


def _appendages() -> list[dict]:
    """Name, joint count, direction and shape of each appendage, in skeleton order."""
    out = []
    arm_phis = [k * 36.0 for k in range(10) if k not in (0, 5)]
    for i, phi in enumerate(arm_phis):
        front = np.sin(np.radians(phi))          # +1 towards the camera, -1 away
        out.append(dict(name=f"arm{i}", joints=ARM_JOINTS, phi=phi, length=0.56 + 0.04 * (i % 2),
                        alpha0=48.0 - 18.0 * front, bend=-28.0, r0=0.025, r1=0.0045, club=0.0))
    # The tentacles rest raised out to the sides, like a performer's arms in the T-pose that a
    # BVH's zero rotations describe: a walking performer's hanging, swinging arms then bring
    # them down to hang and swing beside the arms.
    for name, phi in (("tentacle0", 180.0), ("tentacle1", 0.0)):
        out.append(dict(name=name, joints=TENTACLE_JOINTS, phi=phi, length=1.0,
                        alpha0=96.0, bend=-22.0, r0=0.026, r1=0.010, club=0.016))
    return out


def _curve(spec: dict, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre-line points (N, 3) at arc lengths ``s`` (N,) (negative: straight back into the
    head), the outward horizontal axis and the unit normal pointing to the sucker side."""
    phi = np.radians(spec["phi"])
    o = np.array([np.cos(phi), 0.0, np.sin(phi)])
    down = np.array([0.0, -1.0, 0.0])
    base = np.array([0.0, RING_Y, 0.0]) + RING_RADIUS * o
    a0 = np.radians(spec["alpha0"])
    k = np.radians(spec["bend"]) / spec["length"]
    u = np.clip(s, 0.0, None)
    # Constant curvature: the angle from straight down goes a0 → a0 + bend along the length.
    if abs(k) > 1e-9:
        along_o = (np.cos(a0) - np.cos(a0 + k * u)) / k
        along_d = (np.sin(a0 + k * u) - np.sin(a0)) / k
    else:
        along_o, along_d = np.sin(a0) * u, np.cos(a0) * u
    back = np.clip(s, None, 0.0)
    along_o = along_o + np.sin(a0) * back
    along_d = along_d + np.cos(a0) * back
    pts = base + along_o[:, None] * o + along_d[:, None] * down
    return pts, o, down


def _radius(spec: dict, s: np.ndarray) -> np.ndarray:
    L = spec["length"]
    x = np.clip(s / L, 0.0, 1.0)
    r = spec["r1"] + (spec["r0"] - spec["r1"]) * (1.0 - x) ** 1.2
    if spec["club"]:
        r = r + spec["club"] * np.exp(-(((x - 0.86) / 0.065) ** 2))
    return r


def _appendage_mesh(spec: dict, vertex_budget: float):
    """Closed tube of one appendage; its base is buried in the head."""
    L = spec["length"]
    buried = 0.035
    r0, r_tip = spec["r0"], float(_radius(spec, np.array([L]))[0])
    s_dense = np.concatenate([
        -buried - r0 * np.cos(np.linspace(0.0, np.pi / 2, 12)),       # rounded base cap
        np.linspace(-buried, L, 600)[1:],
        L + r_tip * np.sin(np.linspace(0.0, np.pi / 2, 16))[1:],      # rounded tip
    ])
    r_dense = _radius(spec, s_dense)
    r_dense[:12] = r0 * np.sin(np.linspace(0.0, np.pi / 2, 12))
    r_dense[-15:] = r_tip * np.cos(np.linspace(0.0, np.pi / 2, 16))[1:]
    r_dense[0] = r_dense[-1] = 0.0
    segments = int(np.clip(round(14.0 * np.sqrt(vertex_budget / 1250.0)), 6, 48))
    rings = max(int(vertex_budget / segments), 8)
    s, r = meshgen.arc_resample(s_dense, r_dense, rings + 2)
    r[0] = r[-1] = 0.0
    centres, o, down = _curve(spec, s)
    # Seed the ring frame with the curve's in-plane normal so directions line up with the
    # sucker side without an extra transform.
    t0 = centres[2] - centres[1]
    t0 /= np.linalg.norm(t0)
    n0 = np.cross(np.cross(o, down), t0)
    v, tri, d = meshgen.tube(centres, r, segments, normal0=n0)
    # Suckers face the squid's axis and the ground: the side opposite the curve's outer normal.
    tang = np.gradient(centres, axis=0)
    tang /= np.linalg.norm(tang, axis=1, keepdims=True)
    outer = np.cross(tang, np.cross(o, down))
    outer /= np.linalg.norm(outer, axis=1, keepdims=True)
    outer_v = np.concatenate([outer[:1], np.repeat(outer[1:-1], segments, axis=0), outer[-1:]])
    inner = -np.einsum("ij,ij->i", d, outer_v)
    mix = np.clip((inner - 0.15) / 0.6, 0.0, 1.0)
    mix = mix * mix * (3 - 2 * mix)
    col = (1 - mix)[:, None] * _BASE + mix[:, None] * _SUCKER
    return v, tri, col


def _fin_shape(v: np.ndarray) -> np.ndarray:
    """Taper ellipsoid points (N, 3) into the arrow-head fin (in place; returned)."""
    v[:, 0] *= 1.0 - FIN_TAPER * (v[:, 1] - FIN_CENTRE[1]) / FIN_RADII[1]
    return v


def fin_tips() -> np.ndarray:
    """(2, 3) float64: the outermost points of the fin on +X and -X (unscaled), where
    ``fin_l`` and ``fin_r`` sit."""
    phi = np.linspace(0.0, np.pi, 20001)
    outline = np.stack([FIN_RADII[0] * np.sin(phi), FIN_CENTRE[1] - FIN_RADII[1] * np.cos(phi),
                        np.zeros_like(phi)], 1)
    tip = _fin_shape(outline)[int(np.argmax(outline[:, 0]))]
    return np.array([tip, tip * np.array([-1.0, 1.0, 1.0])])


def _body_mesh(vertex_budget: float):
    """Head and mantle as one body of revolution around +Y, rounded below, pointed on top."""
    from scipy.interpolate import PchipInterpolator

    a_y, a_r = 0.10, 0.086
    phi = np.linspace(0.0, np.pi / 2, 40)
    y_head = HEAD_CENTRE_Y - a_y * np.cos(phi)
    r_head = a_r * np.sin(phi)
    ctrl_y = np.array([HEAD_CENTRE_Y, 0.01, 0.06, 0.13, 0.22, 0.40, 0.55, 0.70, 0.80, 0.86])
    ctrl_r = np.array([a_r, 0.082, 0.078, 0.100, 0.112, 0.106, 0.092, 0.058, 0.026, 0.0])
    y_top = np.linspace(HEAD_CENTRE_Y, ctrl_y[-1], 400)[1:]
    r_top = PchipInterpolator(ctrl_y, ctrl_r)(y_top)
    y_dense = np.concatenate([y_head, y_top])
    r_dense = np.concatenate([r_head, r_top])
    segments = int(np.clip(round(56.0 * np.sqrt(vertex_budget / 6000.0)), 12, 160))
    rings = max(int(vertex_budget / segments), 8)
    y, r = meshgen.arc_resample(y_dense, r_dense, rings + 2)
    r[0] = r[-1] = 0.0
    centres = np.stack([np.zeros_like(y), y, np.zeros_like(y)], -1)
    v, tri, _ = meshgen.tube(centres, r, segments, normal0=(1.0, 0.0, 0.0))
    # Lighter head, a deeper red towards the mantle tip, faint chromatophore banding.
    h = np.clip((v[:, 1] - HEAD_CENTRE_Y) / 0.9, 0.0, 1.0)[:, None]
    spots = 0.04 * np.sin(40.0 * v[:, 1] + 9.0 * np.arctan2(v[:, 2], v[:, 0]))[:, None]
    col = (1 - h) * np.array([0.93, 0.55, 0.42]) + h * np.array([0.78, 0.28, 0.24]) + spots
    return v, tri, np.clip(col, 0.0, 1.0)


def _skeleton(specs: list[dict]) -> tuple[Skeleton, list[np.ndarray]]:
    names = ["mantle", "mantle_1", "mantle_2", "mantle_tip"]
    world = [np.zeros(3), np.array([0.0, 0.22, 0.0]), np.array([0.0, 0.45, 0.0]), np.array([0.0, 0.68, 0.0])]
    parent = [-1, 0, 1, 2]
    for spec in specs:
        n = spec["joints"]
        # Half a bone of mesh lies beyond the last joint: the leaf's share of the skin.
        s = BASE_JOINT_S + np.arange(n) * (spec["length"] - BASE_JOINT_S) / (n - 0.5)
        pts, _, _ = _curve(spec, s)
        for k in range(n):
            parent.append(0 if k == 0 else len(names) - 1)
            names.append(f"{spec['name']}_{k}")
            world.append(pts[k])
    # Last, so that the joints before them keep the indices they always had.
    for name, tip in zip(FIN_NAMES, fin_tips()):
        parent.append(names.index("mantle_2"))
        names.append(name)
        world.append(tip)
    world = np.array(world) * SCALE
    par = np.array(parent)
    offset = world - np.where(par[:, None] >= 0, world[np.maximum(par, 0)], 0.0)
    return Skeleton(names, par, offset), world


def _fin_segments(skeleton: Skeleton):
    """Extra skin segments along each fin, from where it leaves the mantle to its tip, voting
    for the fin joint: (start (2, 3), end (2, 3), joint (2,)), scaled like the skeleton."""
    pos, _ = skeleton.rest_world()
    joint = np.array([skeleton.index(n) for n in FIN_NAMES])
    tip = pos[joint]
    axis = np.stack([np.zeros(2), tip[:, 1], np.zeros(2)], 1)
    return axis + FIN_ROOT_SHARE * (tip - axis), tip, joint


def _skin_weights(verts, tris, skeleton: Skeleton, vgroup, mask):
    """``skin_weights.automatic_weights`` with its defaults, except that the fin segments get a
    wider blend (``FIN_SOFT``): the fin is flat and coarsely meshed, and the default blend would
    change its weights by more than the rest of the skin between two neighbouring vertices."""
    start, end, seg_joint, seg_bone = skin_weights.bone_segments(skeleton)
    soft = 0.3 * float(np.median(np.linalg.norm(end - start, axis=1)[seg_joint != seg_bone]))
    fa, fb, fj = _fin_segments(skeleton)
    start = np.concatenate([start, _HEAD_AXIS[0] * SCALE, fa])
    end = np.concatenate([end, _HEAD_AXIS[1] * SCALE, fb])
    seg_joint = np.concatenate([seg_joint, _HEAD_AXIS[2], fj])
    softs = np.full(len(seg_joint), soft)
    softs[-len(fj):] = FIN_SOFT * SCALE
    w = skin_weights.distance_weights(verts, start, end, seg_joint, skeleton.joint_count,
                                      mask[vgroup], 4.0, softs)
    return skin_weights.top_influences(skin_weights.smooth_weights(w, tris, 16, 0.5), 4)


def _segment_groups(skeleton: Skeleton, specs: list[dict]) -> np.ndarray:
    """(5 + appendages, S + 3) bool: the segments each group of vertices may be weighted to.
    Rows: the body (with the eyes), each appendage, the top of the body (above ``FIN_BAND_Y``)
    on +X, the same on -X, the +X fin, the -X fin; the last three columns are the extra
    segments (the head axis, then the fin segments of :func:`_fin_segments`, ``fin_l`` on +X
    first)."""
    _, _, seg_joint, seg_bone = skin_weights.bone_segments(skeleton)
    names = skeleton.names
    prefix = [n.rsplit("_", 1)[0] for n in names]
    s = len(seg_joint)
    mask = np.zeros((5 + len(specs), s + 3), dtype=bool)
    body_joint = np.array([p == "mantle" or n == "mantle" for n, p in zip(names, prefix)])
    fin_joint = np.array([n in FIN_NAMES for n in names])
    # The body does not see the appendages: their first joint sits a little outside the head,
    # so the root's bone reaches into each appendage's base and owns both sides of the seam.
    mask[0, :s] = body_joint[seg_joint]
    mask[0, s] = True       # the head's own axis (see _HEAD_AXIS)
    # The fins see the body's bones but not the bones mantle_2 → fin tip, which run through the
    # fin and would hand it back to mantle_2, nor the fin joints' leaf segments beyond the tips:
    # the fin segments alone, with their wider blend, give the fins their weights.
    fins = body_joint[seg_joint] & ~fin_joint[seg_bone]
    mask[-2, :s] = mask[-1, :s] = fins
    # The top of the body sees the fin segments too, so that the weights agree across the seam
    # where a fin leaves the mantle; each side of it and each fin sees its own side's fin only,
    # so that nothing on the other side follows a fin (and nothing below, the head and arms).
    mask[-4] = mask[-3] = mask[0]
    for row, col in ((-4, s + 1), (-2, s + 1), (-3, s + 2), (-1, s + 2)):
        mask[row, col] = True
    order = np.argsort([spec["phi"] for spec in specs])
    ring_pos = np.empty(len(specs), dtype=int)
    ring_pos[order] = np.arange(len(specs))
    for g, spec in enumerate(specs, start=1):
        own = np.array([p == spec["name"] for p in prefix])
        mask[g, :s] = own[seg_joint] | ((seg_joint == 0) & own[seg_bone])
        # Neighbouring bases touch (a web between the arms): each side of that seam sees both
        # first bones, so the weights agree across it.
        for step in (-1, 1):
            other = specs[order[(ring_pos[g - 1] + step) % len(specs)]]["name"]
            mask[g, :s] |= np.array([n == f"{other}_0" for n in names])[seg_joint]
    return mask


LEFT_LEG = ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"]
RIGHT_LEG = ["RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"]
SPINE = ["LowerBack", "Spine", "Spine1", "Neck"]


def _body_binds() -> list[tuple[list[str], list[str]]]:
    """The rest of a CMU-named performer onto the rest of the squid, as in a mirror like the
    tentacles: the left leg swings the arms on screen left (−X: arms 2, 3 in front, 4 behind),
    the right leg those on screen right (arms 1, 0, 7), the spine bends the mantle above its
    root (binding the root's own bone would turn the whole squid)."""
    arm = lambda i: [f"arm{i}_{k}" for k in range(ARM_JOINTS)]  # noqa: E731
    return ([(LEFT_LEG, arm(i)) for i in (2, 3, 4)] + [(RIGHT_LEG, arm(i)) for i in (1, 0, 7)]
            + [(SPINE, ["mantle_1", "mantle_2", "mantle_tip"])])


def build_squid(vertices: int = 24000) -> Character:
    """The squid scene with about ``vertices`` mesh vertices (at least 2000).

    Returns a Character whose skin is one watertight, manifold mesh: float32 rest vertices and
    normals, int32 outward-wound triangles, per-vertex colours, four smooth influences per
    vertex, inverse_bind (J, 4, 4) from the rest pose."""
    from scipy.spatial import cKDTree

    budget = max(int(vertices), 2000) / _UNION_KEEP
    specs = _appendages()
    parts = [_body_mesh(budget * _SHARE["body"])]
    groups = [0]
    for spec in specs:
        kind = "arm" if spec["name"].startswith("arm") else "tentacle"
        parts.append(_appendage_mesh(spec, budget * _SHARE[kind]))
        groups.append(len(groups))
    fin_rings = max(int(np.sqrt(budget * _SHARE["fin"] / 2.0)), 6)
    fv, ft, _ = meshgen.ellipsoid(FIN_CENTRE, FIN_RADII, fin_rings, 2 * fin_rings)
    # Narrow the top and widen the bottom: an arrow-head fin rather than a disc.
    _fin_shape(fv)
    fy = np.clip((fv[:, 1] - 0.51) / 0.3, 0, 1)[:, None]
    parts.append((fv, ft, (1 - fy) * np.array([0.90, 0.47, 0.38]) + fy * np.array([0.80, 0.32, 0.27])))
    groups.append(len(specs) + 3)   # the fins (split by side below)
    eye_rings = max(int(np.sqrt(budget * _SHARE["eye"] / 4.0)), 5)
    for side in (-1.0, 1.0):
        ev, et, _ = meshgen.ellipsoid((side * 0.074, HEAD_CENTRE_Y + 0.005, 0.018), (0.024, 0.028, 0.024),
                                      eye_rings, 2 * eye_rings)
        parts.append((ev, et, np.tile(_EYE, (len(ev), 1))))
        groups.append(0)

    verts, tris = meshgen.union([(v, t) for v, t, _ in parts])
    verts *= SCALE
    # Colours and groups follow the nearest vertex of the parts: the union only adds vertices
    # on the seams, where either neighbour's value is right.
    src_v = np.concatenate([p[0] for p in parts])
    src_c = np.concatenate([p[2] for p in parts])
    src_g = np.concatenate([np.full(len(p[0]), g) for p, g in zip(parts, groups)])
    _, near = cKDTree(src_v).query(verts / SCALE)
    colors = src_c[near]
    vgroup = src_g[near]
    # The top of the body by side, and the fins by side (see _segment_groups).
    top = (vgroup == 0) & (verts[:, 1] > FIN_BAND_Y * SCALE)
    vgroup[top] = np.where(verts[top, 0] < 0.0, len(specs) + 2, len(specs) + 1)
    fin = vgroup == len(specs) + 3
    vgroup[fin] = np.where(verts[fin, 0] < 0.0, len(specs) + 4, len(specs) + 3)

    skeleton, _ = _skeleton(specs)
    mask = _segment_groups(skeleton, specs)
    joints, weights = _skin_weights(verts, tris, skeleton, vgroup, mask)
    pos, rot = skeleton.rest_world()
    bind = np.tile(np.eye(4), (skeleton.joint_count, 1, 1))
    bind[:, :3, :3] = quat.to_matrix(rot)
    bind[:, :3, 3] = pos
    skin = Skin(rest_vertices=verts, rest_normals=meshgen.vertex_normals(verts, tris), triangles=tris,
                joints=joints, weights=weights, inverse_bind=np.linalg.inv(bind), colors=colors, name="squid")
    binds = [(["LeftArm", "LeftForeArm", "LeftHand"], [f"tentacle0_{k}" for k in range(TENTACLE_JOINTS)]),
             (["RightArm", "RightForeArm", "RightHand"], [f"tentacle1_{k}" for k in range(TENTACLE_JOINTS)])]
    binds += _body_binds()
    # "camera" is the front view matching and the mirror are defined in; "show_camera" a
    # three-quarter view from above the front right, where the arms' swing towards and away
    # from the viewer shows too (the demo).
    meta = {"camera": {"eye": [0.0, 0.25, 3.0], "target": [0.0, -0.07, 0.0], "up": [0.0, 1.0, 0.0]},
            "show_camera": {"eye": [1.5, 0.8, 2.6], "target": [0.0, -0.12, 0.0], "up": [0.0, 1.0, 0.0]},
            "mirror": "LeftArm drives tentacle0 on screen left (-X) of the front camera"}
    return Character(name="squid", skeleton=skeleton, skin=skin, default_binds=binds, meta=meta)
