"""BVH motion files: a reader into :class:`components.motion.Clip` and a writer.

Reading
-------
``read_bvh(path)`` / ``parse_bvh(text, source_name)`` accept what real files contain: any mix of
tabs, spaces, CRLF and LF; joint names with colons (``mixamorig:Hips``); per-joint channel
orders; position channels on any joint; several ROOTs; a ``Frames:`` count that disagrees with
the data (the data wins, ``clip.warnings`` gets one line).

Conventions of the result:

- joints are in file (depth-first) order; every ``End Site`` becomes an extra leaf joint named
  ``"<parent>_end"`` (made unique if that name is taken) with the End Site's OFFSET and no
  channels, so chain tips exist; their names are listed in ``clip.meta["end_sites"]``;
- rotation channels compose left to right in the order listed: ``Zrotation Xrotation
  Yrotation`` means ``R = Rz · Rx · Ry`` (intrinsic), angles in degrees;
- position channels replace the matching components of that joint's OFFSET as its local
  translation for that frame (components without a channel keep the OFFSET);
- ``skeleton.offset`` = OFFSETs, ``rest_rotation`` = identity, ``times = arange(F) · frame_time``.

``clip.meta`` holds ``channels`` ({joint: [channel names]}), ``channel_list`` ([(joint, channel)]
in data-column order), ``raw`` ((F, C) float64, the numbers as read), ``frame_time``,
``declared_frames``, ``end_sites``, ``rotation_orders`` ({joint: "ZXY"}) and ``source``.

A file that cannot be read raises :class:`engine.errors.FormatError` with one line naming the
file and the line.

Writing
-------
``write_bvh`` writes one ROOT per skeleton root; position joints get ``Xposition Yposition
Zposition`` followed by the rotation channels, the others rotation channels only. A leaf joint
whose name ends in ``_end`` is written as an End Site; any other leaf gets a zero-length End Site
(so reading the file back adds one ``<leaf>_end`` joint per such leaf).
"""
from __future__ import annotations

import os

import numpy as np

from animesh.components import quat
from animesh.components.motion import Clip
from animesh.components.skeleton import NAME_SEPARATORS, Skeleton
from animesh.engine.errors import FormatError
from animesh.engine.fileio import atomic_write
from animesh.engine.limits import MAX_DEPTH, MAX_DISTANCE, MAX_JOINTS, MAX_POSES, MAX_WORD

MAX_BYTES = 512 << 20          # of BVH text: 10 million poses of a 30-joint file take ~250 MB

_CHANNELS = {
    "xposition": ("Xposition", "p", 0), "yposition": ("Yposition", "p", 1),
    "zposition": ("Zposition", "p", 2), "xrotation": ("Xrotation", "r", 0),
    "yrotation": ("Yrotation", "r", 1), "zrotation": ("Zrotation", "r", 2),
}


class _Joint:
    __slots__ = ("name", "parent", "offset", "channels", "end_site", "line")

    def __init__(self, name: str, parent: int, end_site: bool, line: int) -> None:
        self.name = name
        self.parent = parent
        self.offset: list[float] | None = None
        self.channels: list[str] = []
        self.end_site = end_site
        self.line = line


def read_bvh(path) -> Clip:
    """Read a BVH file into a Clip (see the module docstring for the conventions)."""
    name = os.fspath(path)
    try:
        with open(name, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
        if len(data) > MAX_BYTES:
            raise FormatError(f"{name}: over {MAX_BYTES >> 20} MiB, the limit of a BVH file")
    except OSError as e:
        raise FormatError(f"{name}: cannot read: {e.strerror or e}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    clip = parse_bvh(text, name)
    clip.meta["source"] = name
    return clip


def _num(tok: str, where: str, ln: int, limit: float = np.inf) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise FormatError(f"{where}: line {ln}: {tok[:40]!r} is not a number") from None
    if not np.isfinite(v):
        raise FormatError(f"{where}: line {ln}: {tok[:40]!r} is not a finite number")
    if abs(v) > limit:
        raise FormatError(f"{where}: line {ln}: {tok[:40]} is beyond ±{limit:g}, the limit of a distance")
    return v


def _parse_hierarchy(lines: list[str], where: str) -> tuple[list[_Joint], int]:
    """Joints in file order and the index of the MOTION line."""
    toks: list[tuple[str, int]] = []
    motion_at = -1
    for i, line in enumerate(lines):
        parts = line.split()
        if parts and parts[0].upper() == "MOTION":
            motion_at = i
            break
        if not parts:
            continue
        if max(map(len, parts)) > MAX_WORD:
            raise FormatError(f"{where}: line {i + 1}: a word of {max(map(len, parts))} characters "
                              f"(the limit is {MAX_WORD})")
        toks.extend((p, i + 1) for p in parts)
        # Stop early on a hierarchy past the ceilings (the parse below names the exact place).
        if len(toks) > 16 * (MAX_JOINTS + 1):
            raise FormatError(f"{where}: line {i + 1}: the hierarchy is longer than {MAX_JOINTS} joints can be")
    if not toks and motion_at < 0:
        raise FormatError(f"{where}: line 1: empty file, expected HIERARCHY")
    joints: list[_Joint] = []
    named: set[str] = set()
    stack: list[int] = []
    pending: int | None = None
    k = 0
    n = len(toks)

    def need(count: int, what: str, ln: int) -> list[str]:
        if k + count > n:
            raise FormatError(f"{where}: line {ln}: {what} is cut short")
        return [t for t, _ in toks[k:k + count]]

    if toks and toks[0][0].upper() != "HIERARCHY":
        raise FormatError(f"{where}: line {toks[0][1]}: expected HIERARCHY, found {toks[0][0]!r}")
    k = 1 if toks else 0
    while k < n:
        tok, ln = toks[k]
        key = tok.upper()
        k += 1
        if pending is not None and tok != "{":
            raise FormatError(f"{where}: line {ln}: expected '{{' after {joints[pending].name!r}, found {tok!r}")
        if key in ("ROOT", "JOINT"):
            if key == "ROOT" and stack:
                raise FormatError(f"{where}: line {ln}: ROOT inside joint {joints[stack[-1]].name!r}")
            if key == "JOINT" and not stack:
                raise FormatError(f"{where}: line {ln}: JOINT outside any ROOT")
            if stack and joints[stack[-1]].end_site:
                raise FormatError(f"{where}: line {ln}: an End Site cannot have children")
            name_parts = []
            while k < n and toks[k][1] == ln and toks[k][0] != "{":
                name_parts.append(toks[k][0])
                k += 1
            if not name_parts:
                raise FormatError(f"{where}: line {ln}: {tok} without a name")
            jname = " ".join(name_parts)
            if jname in named:
                raise FormatError(f"{where}: line {ln}: joint name {jname[:80]!r} is used twice")
            named.add(jname)
            _check_growth(joints, stack, where, ln)
            joints.append(_Joint(jname, stack[-1] if stack else -1, False, ln))
            pending = len(joints) - 1
        elif key == "END":
            if k < n and toks[k][0].upper() == "SITE":
                k += 1
            if not stack:
                raise FormatError(f"{where}: line {ln}: End Site outside any joint")
            if joints[stack[-1]].end_site:
                raise FormatError(f"{where}: line {ln}: an End Site cannot have children")
            _check_growth(joints, stack, where, ln)
            joints.append(_Joint(joints[stack[-1]].name + "_end", stack[-1], True, ln))
            pending = len(joints) - 1
        elif tok == "{":
            if pending is None:
                raise FormatError(f"{where}: line {ln}: '{{' without a ROOT, JOINT or End Site")
            stack.append(pending)
            pending = None
        elif tok == "}":
            if not stack:
                raise FormatError(f"{where}: line {ln}: '}}' without a matching '{{'")
            j = joints[stack.pop()]
            if j.offset is None:
                raise FormatError(f"{where}: line {ln}: {j.name!r} has no OFFSET")
        elif key == "OFFSET":
            if not stack:
                raise FormatError(f"{where}: line {ln}: OFFSET outside any joint")
            vals = need(3, "OFFSET", ln)
            joints[stack[-1]].offset = [_num(v, where, ln, MAX_DISTANCE) for v in vals]
            k += 3
        elif key == "CHANNELS":
            if not stack:
                raise FormatError(f"{where}: line {ln}: CHANNELS outside any joint")
            j = joints[stack[-1]]
            if j.end_site:
                raise FormatError(f"{where}: line {ln}: an End Site has no CHANNELS")
            (cnt_tok,) = need(1, "CHANNELS", ln)
            try:
                cnt = int(cnt_tok)
            except ValueError:
                raise FormatError(f"{where}: line {ln}: channel count {cnt_tok!r} is not an integer") from None
            k += 1
            if cnt < 0 or cnt > 6:
                raise FormatError(f"{where}: line {ln}: channel count {cnt} (a joint has 0 to 6 channels)")
            names = need(cnt, f"CHANNELS {cnt}", ln)
            k += cnt
            chans = []
            for c in names:
                spec = _CHANNELS.get(c.lower())
                if spec is None:
                    raise FormatError(f"{where}: line {ln}: unknown channel {c!r}")
                if spec[0] in chans:
                    raise FormatError(f"{where}: line {ln}: channel {spec[0]} listed twice")
                chans.append(spec[0])
            j.channels = chans
        else:
            raise FormatError(f"{where}: line {ln}: unexpected {tok!r} in the hierarchy")
    last_line = toks[-1][1] if toks else 1
    if pending is not None:
        raise FormatError(f"{where}: line {last_line}: {joints[pending].name!r} has no '{{'")
    if stack:
        at = motion_at + 1 if motion_at >= 0 else last_line
        raise FormatError(f"{where}: line {at}: joint {joints[stack[-1]].name!r} is not closed")
    if not joints:
        raise FormatError(f"{where}: line {last_line}: no ROOT in the hierarchy")
    if motion_at < 0:
        raise FormatError(f"{where}: line {last_line}: no MOTION section")
    return joints, motion_at


def _check_growth(joints: list, stack: list, where: str, ln: int) -> None:
    if len(joints) >= MAX_JOINTS:
        raise FormatError(f"{where}: line {ln}: more than {MAX_JOINTS} joints, the limit of a skeleton")
    if len(stack) >= MAX_DEPTH:
        raise FormatError(f"{where}: line {ln}: joints nested more than {MAX_DEPTH} deep, the limit of a skeleton")


def _header_value(line: str, label: str, where: str, ln: int) -> str:
    body = line.strip()
    head, sep, value = body.partition(":")
    if not sep or " ".join(head.split()).lower() != label.lower():
        raise FormatError(f"{where}: line {ln}: expected '{label}:', found {body[:40]!r}")
    value = value.strip()
    if not value:
        raise FormatError(f"{where}: line {ln}: '{label}:' without a value")
    return value


def parse_bvh(text: str, source_name: str = "<bvh>") -> Clip:
    """Parse BVH text into a Clip; ``source_name`` names the file in errors and the clip."""
    where = source_name
    if text.startswith("\ufeff"):
        text = text[1:]
    lines = text.splitlines()
    joints, motion_at = _parse_hierarchy(lines, where)

    # Header lines after MOTION (blank lines allowed between them).
    i = motion_at + 1
    header: list[tuple[str, int]] = []
    while i < len(lines) and len(header) < 2:
        if lines[i].strip():
            header.append((lines[i], i + 1))
        i += 1
    if len(header) < 1:
        raise FormatError(f"{where}: line {motion_at + 1}: MOTION without 'Frames:'")
    fr_val = _header_value(header[0][0], "Frames", where, header[0][1])
    try:
        declared = int(fr_val)
    except ValueError:
        raise FormatError(f"{where}: line {header[0][1]}: frame count {fr_val!r} is not an integer") from None
    if declared < 0:
        raise FormatError(f"{where}: line {header[0][1]}: negative frame count {declared}")
    if len(header) < 2:
        raise FormatError(f"{where}: line {header[0][1]}: 'Frames:' without 'Frame Time:' after it")
    ft_line = header[1][1]
    frame_time = _num(_header_value(header[1][0], "Frame Time", where, ft_line), where, ft_line)
    if frame_time < 0:
        raise FormatError(f"{where}: line {ft_line}: negative frame time {frame_time}")

    chan_list = [(j.name, c) for j in joints for c in j.channels]
    n_ch = len(chan_list)
    # Before any row is parsed: the lines left can only be fewer frames than this.
    if (len(lines) - i) * len(joints) > MAX_POSES:
        n_rows = sum(1 for li in range(i, len(lines)) if lines[li].strip())
        if n_rows * len(joints) > MAX_POSES:
            raise FormatError(f"{where}: {n_rows} frames × {len(joints)} joints is over the limit of "
                              f"{MAX_POSES} poses")
    rows: list[list[str]] = []
    for li in range(i, len(lines)):
        parts = lines[li].split()
        if not parts:
            continue
        if len(parts) != n_ch:
            kind = "is cut short" if len(parts) < n_ch else "has too many values"
            raise FormatError(f"{where}: line {li + 1}: frame {len(rows) + 1} {kind}: "
                              f"{len(parts)} values, expected {n_ch}")
        rows.append(parts)
        rows[-1].append(str(li + 1))  # keep the line number for errors below
    n_frames = len(rows)
    try:
        raw = np.array([r[:-1] for r in rows], dtype=np.float64).reshape(n_frames, n_ch)
    except ValueError:
        raw = np.empty((n_frames, n_ch))
        for f, r in enumerate(rows):
            raw[f] = [_num(v, where, int(r[-1])) for v in r[:-1]]
    if not np.all(np.isfinite(raw)):
        f = int(np.argmax(~np.all(np.isfinite(raw), axis=1)))
        raise FormatError(f"{where}: line {rows[f][-1]}: frame {f + 1} holds a value that is not finite")
    pos_cols = [c for c, (_, ch) in enumerate(chan_list) if ch.endswith("position")]
    if pos_cols and n_frames and np.abs(raw[:, pos_cols]).max() > MAX_DISTANCE:
        f = int(np.argmax(np.abs(raw[:, pos_cols]).max(axis=1) > MAX_DISTANCE))
        raise FormatError(f"{where}: line {rows[f][-1]}: frame {f + 1} moves a joint beyond ±{MAX_DISTANCE:g}, "
                          "the limit of a distance")
    if frame_time == 0 and n_frames > 1:
        raise FormatError(f"{where}: line {ft_line}: frame time 0 with {n_frames} frames")

    warnings: list[str] = []
    if n_frames != declared:
        warnings.append(f"{where}: header says {declared} frames, the file holds {n_frames}; using {n_frames}")

    # End Site names: "<parent>_end", made unique against every other name.
    taken = {j.name for j in joints if not j.end_site}
    end_sites = []
    for j in joints:
        if j.end_site:
            base = j.name
            cand, s = base, 2
            while cand in taken:
                cand, s = f"{base}{s}", s + 1
            j.name = cand
            taken.add(cand)
            end_sites.append(cand)

    names = [j.name for j in joints]
    parent = [j.parent for j in joints]
    offset = np.array([j.offset for j in joints], dtype=np.float64).reshape(-1, 3)
    try:
        skeleton = Skeleton(names, parent, offset)
    except ValueError as e:
        raise FormatError(f"{where}: line 1: {e}") from None

    rot, trans = _channels_to_pose(joints, raw, offset)
    clip = Clip(skeleton=skeleton, times=np.arange(n_frames, dtype=np.float64) * frame_time,
                local_rotations=rot, local_translations=trans,
                name=os.path.splitext(os.path.basename(source_name))[0], warnings=warnings)
    clip.meta.update(
        channels={j.name: list(j.channels) for j in joints if not j.end_site},
        channel_list=chan_list,
        raw=raw,
        frame_time=frame_time,
        declared_frames=declared,
        end_sites=end_sites,
        rotation_orders={j.name: "".join(c[0] for c in j.channels if c.endswith("rotation"))
                         for j in joints if not j.end_site},
        source=source_name,
    )
    return clip


def _channels_to_pose(joints: list[_Joint], raw: np.ndarray, offset: np.ndarray):
    """Local rotations (F, J, 4) and translations (F, J, 3) from the raw channel columns.

    Vectorised over frames and joints: slot k multiplies in every joint's k-th rotation channel
    (identity where a joint has fewer), so three quaternion products cover any mix of orders."""
    f, jn = raw.shape[0], len(joints)
    trans = np.broadcast_to(offset, (f, jn, 3)).copy()
    padded = np.concatenate([raw, np.zeros((f, 1))], axis=1)  # last column: angle 0
    zero_col = raw.shape[1]
    slot_col = np.full((3, jn), zero_col, dtype=np.int64)
    slot_axis = np.zeros((3, jn), dtype=np.int64)
    col = 0
    for ji, j in enumerate(joints):
        k = 0
        for c in j.channels:
            _, kind, axis = _CHANNELS[c.lower()]
            if kind == "p":
                trans[:, ji, axis] = raw[:, col]
            else:
                slot_col[k, ji] = col
                slot_axis[k, ji] = axis
                k += 1
            col += 1
    rot = quat.identity((f, jn))
    jj = np.arange(jn)
    for k in range(3):
        if np.all(slot_col[k] == zero_col):
            break
        half = np.deg2rad(padded[:, slot_col[k]]) * 0.5  # (F, J)
        e = np.zeros((f, jn, 4))
        e[:, jj, slot_axis[k]] = np.sin(half)
        e[..., 3] = np.cos(half)
        rot = quat.multiply(rot, e)
    return rot, trans


# ---------------------------------------------------------------------------- writing

def _matrix_to_euler(m: np.ndarray, order: str) -> np.ndarray:
    """(N, 3, 3) rotation matrices to (N, 3) angles in degrees with ``R = R_a(e0) R_b(e1) R_c(e2)``
    for ``order = "abc"`` (three distinct axes). In gimbal lock the last angle is 0."""
    i, j, k = ("XYZ".index(a) for a in order)
    s = 1.0 if (j - i) % 3 == 1 else -1.0  # even permutation of XYZ
    cb = np.hypot(m[:, i, i], m[:, i, j])
    # atan2 rather than asin: asin loses half the digits near ±90°.
    b = np.arctan2(s * m[:, i, k], cb)
    a = np.arctan2(-s * m[:, j, k], m[:, k, k])
    c = np.arctan2(-s * m[:, i, j], m[:, i, i])
    lock = cb < 1e-12
    if np.any(lock):
        # With c = 0: R = R_i(a) R_j(±90°); the first column of the i–j block gives a.
        a[lock] = np.arctan2(s * m[lock, k, j], m[lock, j, j])
        c[lock] = 0.0
    return np.rad2deg(np.stack([a, b, c], axis=-1))


def bvh_names(names) -> list[str]:
    """Joint names as a BVH file can carry them: every run of whitespace, of the characters
    readers split on (braces, brackets, quotes, commas, semicolons, #) or of ``_`` becomes one ``_``
    (``PB L Hand`` → ``PB_L_Hand``), an empty name becomes ``joint``; a name that then equals an
    earlier one gets ``_2``, ``_3`` … Reading the file back, ``systems.retarget.joints``
    compares names with ``_`` and spaces alike, so the joints find their namesakes again."""
    out: list[str] = []
    taken: set[str] = set()
    for n in names:
        base = NAME_SEPARATORS.sub("_", str(n)) or "joint"
        name, k = base, 2
        while name in taken:
            name, k = f"{base}_{k}", k + 1
        taken.add(name)
        out.append(name)
    return out


def _fmt(v: float) -> str:
    s = f"{v:.10f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def write_bvh(path, skeleton: Skeleton, times, local_rotations, local_translations,
              channel_order: str = "ZXY", position_joints=("root",)) -> None:
    """Write a BVH file.

    skeleton : the joints (depth-first); BVH has no rest rotation, so ``skeleton.rest_rotation``
        is not written: ``local_rotations`` are written as the joints' full local rotations
        (compose the rest rotation in first if yours are relative to it);
    times : (F,) float64 seconds, evenly spaced (the frame time is their mean step);
    local_rotations : (F, J, 4) float64 (x, y, z, w); local_translations : (F, J, 3) float64,
        written as position channels for ``position_joints`` (names; ``"root"`` means every
        skeleton root) and ignored for the other joints, whose OFFSET is the skeleton's;
    channel_order : the rotation order of every joint, e.g. ``"ZXY"`` for
        ``Zrotation Xrotation Yrotation`` (R = Rz · Rx · Ry). Names are written as
        :func:`bvh_names` makes them."""
    order = channel_order.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"channel_order {channel_order!r} must name X, Y and Z once each")
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    f, jn = len(times), skeleton.joint_count
    rot = np.asarray(local_rotations, dtype=np.float64).reshape(f, jn, 4)
    tr = np.asarray(local_translations, dtype=np.float64).reshape(f, jn, 3)
    roots = set(skeleton.roots())
    pos_set = {skeleton.index(n) for n in position_joints if n != "root"}
    if "root" in position_joints:
        pos_set |= roots
    children = [[] for _ in range(jn)]
    for c in range(jn):
        if skeleton.parent[c] >= 0:
            children[skeleton.parent[c]].append(c)
    is_end = [not children[i] and skeleton.names[i].endswith("_end") and i not in roots
              for i in range(jn)]

    out: list[str] = ["HIERARCHY"]
    columns: list[np.ndarray] = []
    rot_cols = {}
    names = bvh_names(skeleton.names)

    def emit(i: int, depth: int) -> None:
        pad = "\t" * depth
        off = " ".join(_fmt(v) for v in skeleton.offset[i])
        if is_end[i]:
            out.extend([f"{pad}End Site", f"{pad}{{", f"{pad}\tOFFSET {off}", f"{pad}}}"])
            return
        out.append(f"{pad}{'ROOT' if i in roots else 'JOINT'} {names[i]}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {off}")
        chans = [f"{a}rotation" for a in order]
        if i in pos_set:
            chans = ["Xposition", "Yposition", "Zposition"] + chans
            columns.append(tr[:, i, :])
        rot_cols[i] = len(columns)
        columns.append(None)  # filled with Euler angles below
        out.append(f"{pad}\tCHANNELS {len(chans)} {' '.join(chans)}")
        for c in children[i]:
            emit(c, depth + 1)
        if not children[i]:
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{", f"{pad}\t\tOFFSET 0.0 0.0 0.0", f"{pad}\t}}"])
        out.append(f"{pad}}}")

    for r in sorted(roots):
        emit(r, 0)
    written = sorted(rot_cols)
    if written:
        mats = quat.to_matrix(rot[:, written, :].reshape(-1, 4))
        eul = _matrix_to_euler(mats, order).reshape(f, len(written), 3)
        for n, i in enumerate(written):
            columns[rot_cols[i]] = eul[:, n, :]
    frame_time = float(np.mean(np.diff(times))) if f > 1 else (1.0 / 30.0)
    out.extend(["MOTION", f"Frames: {f}", f"Frame Time: {frame_time!r}"])
    data = np.concatenate(columns, axis=1) if columns else np.zeros((f, 0))
    for row in data:
        out.append(" ".join(_fmt(v) for v in row))
    text = ("\n".join(out) + "\n").encode("utf-8")
    atomic_write(os.fspath(path), lambda fh: fh.write(text))
