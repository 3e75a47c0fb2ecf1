"""One (motion, target) pair, as a worker runs it: load, bind, replay, write the outputs, return
the report row. The task takes one plain dict (see :mod:`animesh.app.batch.plan`) and imports
only animesh modules, so it runs the same on a local or a remote Dask worker.

A pair never raises: a file that cannot be read or bound is a row with ``status: "failed"`` and
its one-line reason. Outputs are written atomically, the pair's state last, so a worker killed
mid-pair leaves either nothing of the pair or all of it (and at most a hidden ``.*.tmp`` file,
which the runner sweeps).
"""
from __future__ import annotations

import copy
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from types import SimpleNamespace
from pathlib import Path

import numpy as np
from numba.core import event as numba_event

from animesh.app.batch.plan import output_path, state_path
from animesh.app.cmd_match import view_options
from animesh.app.replay import poses_digest, replay_batch, resolve_pairs, save_poses
from animesh.components import quat
from animesh.engine.errors import UserError
from animesh.engine.fileio import write_json
from animesh.engine.jit import warm_up
from animesh.scenes.gltf_export import SampledPoses, export_bvh, export_glb
from animesh.scenes.loaders import load_stream, load_target, parse_bind
from animesh.systems.matching.ranking import match_pairs_for_replay
from animesh.systems.retarget.root_motion import root_translations

TARGET_CACHE_SIZE = 8
LOCAL_WORKER_ENV = "ANIMESH_BATCH_LOCAL_WORKER"  # set by the runner for the workers of its own LocalCluster
_targets: OrderedDict = OrderedDict()  # (spec, mtime, size) → pristine Character, per process
_process: dict = {"setup": None, "reported": False}


def warm_process() -> dict:
    """Load every kernel a pair uses from numba's cache (compiling only what the cache lacks),
    once per process. Returns {"setup_seconds", "kernels_compiled"}."""
    if _process["setup"] is None:
        t0 = time.perf_counter()
        with numba_event.install_recorder("numba:compile") as rec:  # fires on a real compile, not on a cache load
            warm_up()
        compiled = sum(1 for e in rec.buffer if isinstance(e, tuple) and getattr(e[1], "is_start", False))
        _process["setup"] = {"setup_seconds": round(time.perf_counter() - t0, 6), "kernels_compiled": compiled}
    return _process["setup"]


def _first_setup() -> dict | None:
    """The process's set-up figures, for the first pair this process runs only."""
    setup = warm_process()
    if _process["reported"]:
        return None
    _process["reported"] = True
    return setup


def dask_setup(worker=None) -> None:
    """Dask's preload hook (``dask worker --preload animesh.app.batch.task``): import and warm the
    kernels when the worker starts, before its first pair. A worker of the runner's own
    LocalCluster also ignores SIGINT: Ctrl-C reaches the whole process group, and the runner
    stops its workers itself once it has cancelled what had not run."""
    if os.environ.get(LOCAL_WORKER_ENV):
        if threading_is_main():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if not os.environ.get("ANIMESH_DEBUG"):
            # Faults come back as report rows; a worker stopped mid-start by the runner must
            # not print its traceback into the user's terminal (ANIMESH_DEBUG=1 keeps them).
            sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (lives as long as the process)
    warm_process()


def threading_is_main() -> bool:
    return threading.current_thread() is threading.main_thread()


def _target(spec: str):
    """A fresh copy of the target (binding mutates it); each worker loads a file once."""
    try:
        st = os.stat(spec)
        key = (spec, st.st_mtime_ns, st.st_size)
    except OSError:
        key = (spec, 0, 0)
    if key not in _targets:
        _targets[key] = load_target(spec)
        while len(_targets) > TARGET_CACHE_SIZE:
            _targets.popitem(last=False)
    _targets.move_to_end(key)
    return copy.deepcopy(_targets[key])


def local_rotations(parent: np.ndarray, world_rot: np.ndarray) -> np.ndarray:
    """World rotations (T, J, 4) → full local rotations (T, J, 4): each joint's rotation
    relative to its parent's world rotation (a root's is its world rotation)."""
    local = np.array(world_rot, dtype=np.float64, copy=True)
    child = np.flatnonzero(parent >= 0)
    local[:, child] = quat.multiply(quat.conjugate(world_rot[:, parent[child]]), world_rot[:, child])
    return local


def _replace_into(path: Path, write) -> None:
    """``write(tmp_path)`` into a hidden temporary file beside ``path``, then rename it over
    ``path``: a reader sees the old file or the whole new one, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _bindings(pair: dict, character, clip):
    if pair.get("match") is not None:
        view = view_options(SimpleNamespace(**pair["match_view"]), character) if pair.get("match_view") else {}
        return match_pairs_for_replay(clip, character, int(pair["match"]), "stop", **view)
    try:
        return resolve_pairs(character, clip, [parse_bind(b) for b in pair.get("binds") or []])
    except UserError as e:  # say it in the batch's own terms
        batch_terms = str(e).replace("give --bind SRC=TGT", "give it an entry in --bind-file, or --match K")
        raise UserError(batch_terms) from None


def _write_outputs(pair: dict, character, res: dict, names: list[str]) -> list[str]:
    written = []
    times, wp, wr = res["times"], res["world_positions"], res["world_rotations"]
    poses = None
    for fmt in pair["formats"]:
        path = output_path(pair, fmt)
        if fmt == "npz":
            path.parent.mkdir(parents=True, exist_ok=True)
            save_poses(str(path), times, names, wp, wr)
        else:
            if poses is None:  # what FK composed: local rotations, the offsets and the root motion
                sk = character.skeleton
                trans = root_translations(character, times)
                poses = SampledPoses(times, local_rotations(sk.parent, wr),
                                     np.broadcast_to(sk.offset, (len(times),) + sk.offset.shape)
                                     if trans is None else trans)
            if fmt == "glb":
                _replace_into(path, lambda tmp, poses=poses: export_glb(tmp, character, poses, fps=pair["fps"],
                                                                        name=pair["motion_name"]))
            else:
                _replace_into(path, lambda tmp, poses=poses: export_bvh(tmp, character, poses, fps=pair["fps"]))
        written.append(str(path.relative_to(pair["out_dir"])))
    return written


def _samples(res: dict, names: list[str], count: int) -> dict:
    """Joint positions at ``count`` ticks spread over the replay, for a golden file's tolerance
    check: {"ticks": [i], "joint_names": [...], "positions": (S, J, 3) nested lists, 1 µm}."""
    n = len(res["times"])
    ticks = sorted({int(i) for i in np.rint(np.linspace(0, n - 1, min(count, n)))}) if n else []
    pos = np.round(np.asarray(res["world_positions"])[ticks], 6)
    return {"ticks": ticks, "joint_names": names, "positions": pos.tolist()}


def _one_line(e: BaseException) -> str:
    return (str(e).splitlines() or [""])[0]


def _remove_stale(pair: dict) -> None:
    """A pair that failed now keeps no outputs of an earlier run: they no longer match its inputs."""
    for path in [state_path(pair)] + [output_path(pair, f) for f in pair["formats"]]:
        try:
            path.unlink()
        except FileNotFoundError:
            pass


def run_pair(pair: dict) -> dict:
    """Run one pair; returns {"row": the report row, "samples": see :func:`_samples` or None}.

    row: key, target, motion, motion_file, target_file, status ("ok" / "failed"), error (one
    line or None), frames, ticks, duration (s), poses_sha256, warnings, bindings, outputs
    (paths relative to out_dir), seconds (this pair's own wall time; cpu_seconds, its process
    CPU time: less than seconds when the worker waited for a core or the disk), setup_seconds and
    kernels_compiled (the process's first pair only: numba's cache loaded, kernels compiled
    because the cache lacked them), worker (host:pid), input_sha256, finished_at (Unix time,
    when its outputs were whole; ok rows only)."""
    setup = _first_setup()
    t0, c0 = time.perf_counter(), time.process_time()
    row = {"key": pair["key"], "target": pair["target_name"], "motion": pair["motion_name"],
           "motion_file": pair["motion"], "target_file": pair["target"], "status": "failed", "error": None,
           "frames": None, "ticks": None, "duration": None, "poses_sha256": None, "warnings": [],
           "bindings": [], "outputs": [], "seconds": None, "cpu_seconds": None,
           "setup_seconds": setup["setup_seconds"] if setup else 0.0,
           "kernels_compiled": setup["kernels_compiled"] if setup else None,
           "worker": f"{socket.gethostname()}:{os.getpid()}", "input_sha256": pair["input_sha256"]}
    samples = None
    try:
        character = _target(pair["target"])
        clip = load_stream(pair["motion"])
        pairs = _bindings(pair, character, clip)
        character.tracks = list(character.tracks)
        res, _ = replay_batch(character, clip, pairs, dt=pair["dt"], root_motion=pair.get("root_motion"))
        names = [str(n) for n in res["joint_names"]]
        row.update(status="ok", frames=int(clip.frame_count), ticks=len(res["times"]),
                   duration=round(float(res["times"][-1]) if len(res["times"]) else 0.0, 6),
                   poses_sha256=poses_digest(res["times"], names, res["world_positions"], res["world_rotations"]),
                   warnings=list(clip.warnings) + list(character.meta.get("warnings", [])),
                   bindings=[f"{','.join(s)}={','.join(t)}" for s, t in pairs])
        row["outputs"] = _write_outputs(pair, character, res, names)
        samples = _samples(res, names, int(pair.get("samples", 8)))
        row["seconds"] = round(time.perf_counter() - t0, 6)
        row["cpu_seconds"] = round(time.process_time() - c0, 6)
        row["finished_at"] = round(time.time(), 3)
        write_json(state_path(pair), {"row": row, "samples": samples}, indent=None)
    except UserError as e:
        row.update(status="failed", error=_one_line(e), outputs=[])
        samples = None
        _remove_stale(pair)
    except Exception as e:  # noqa: BLE001 (a bug, or a file our readers do not expect: one row, not a stopped batch)
        row.update(status="failed", error=f"internal error: {type(e).__name__}: {_one_line(e)}", outputs=[])
        samples = None
        _remove_stale(pair)
    row["seconds"] = round(time.perf_counter() - t0, 6)
    row["cpu_seconds"] = round(time.process_time() - c0, 6)  # below seconds: the worker waited for a core
    return {"row": row, "samples": samples}
