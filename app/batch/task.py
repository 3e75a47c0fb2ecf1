"""One (motion, target) pair, as a worker runs it: load, bind, replay, and return the report row
with the outputs' bytes. The task takes one plain dict (see :mod:`animesh.app.batch.plan`) and
imports only animesh modules, so it runs the same on a local or a remote Dask worker.

A pair never raises: a file that cannot be read or bound is a row with ``status: "failed"`` and
its one-line reason. A worker never puts an output in its place: it writes each output whole
into the batch's staging folder (when it sees that folder: a worker on the client's machine or
on a shared file system) or returns its bytes, and the client renames or writes it into place
(:mod:`animesh.app.batch.outputs`), so a task still running when the batch is cancelled, or one
that a dead worker left half done, cannot leave an output there.

Each worker process keeps the targets and motions it has loaded (by path, size and mtime), so a
file reaches a worker once however many pairs use it, and warms its kernels when it starts
(:func:`dask_setup` as a preload, or :class:`WarmKernels` as a worker plugin).
"""
from __future__ import annotations

import copy
import io
import os
import signal
import socket
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from types import SimpleNamespace

import numpy as np
from distributed import WorkerPlugin
from numba.core import event as numba_event

from animesh.app.batch.outputs import discard, stage_visible
from animesh.app.cmd_match import view_options
from animesh.app.replay import poses_digest, replay_batch, resolve_pairs
from animesh.engine.errors import UserError
from animesh.engine.jit import warm_up
from animesh.scenes.gltf_export import SampledPoses, export_bvh, export_glb
from animesh.scenes.loaders import load_stream, load_target, parse_bind
from animesh.systems.fk import local_rotations
from animesh.systems.matching.ranking import match_pairs_for_replay
from animesh.systems.retarget.root_motion import root_translations

TARGET_CACHE_SIZE = 8
MOTION_CACHE_SIZE = 64  # a motion is used once per target; a clip is a few MB at most
LOCAL_WORKER_ENV = "ANIMESH_BATCH_LOCAL_WORKER"  # set by the runner for the workers of its own LocalCluster
# A file a worker appends one line to as each pair starts and ends ("start KEY PID", "end KEY PID"),
# when set in the workers' environment: how a cluster's operator (or a test) counts executions.
RUN_LOG_ENV = "ANIMESH_BATCH_RUN_LOG"
_targets: OrderedDict = OrderedDict()  # (spec, mtime, size) → pristine Character, per process
_motions: OrderedDict = OrderedDict()  # (spec, mtime, size) → Clip (binding reads a clip, never changes it)
_process: dict = {"setup": None, "reported": False, "loads": 0, "scratch": None}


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
    kernels when the worker starts, before its first pair, and stop Dask's profiler
    (:func:`stop_profiler`). A worker of the runner's own
    LocalCluster also ignores SIGINT: Ctrl-C reaches the whole process group, and the runner
    stops its workers itself once it has cancelled what had not run."""
    if os.environ.get(LOCAL_WORKER_ENV):
        if threading_is_main():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        if not os.environ.get("ANIMESH_DEBUG"):
            # Faults come back as report rows; a worker stopped mid-start by the runner must
            # not print its traceback into the user's terminal (ANIMESH_DEBUG=1 keeps them).
            sys.stderr = open(os.devnull, "w")  # noqa: SIM115 (lives as long as the process)
    if worker is not None:
        stop_profiler(worker)
    warm_process()


def stop_profiler(worker) -> None:
    """Stop Dask's statistical profiler on ``worker``: it walks the running task's stack 100
    times a second, which cost a pair about an eighth of its CPU time (the dashboard's profile
    page stays empty). Called by the preload, before the worker starts its periodic callbacks."""
    for name in ("profile", "profile-cycle"):
        callback = worker.periodic_callbacks.pop(name, None)
        if callback is not None:
            callback.stop()


def threading_is_main() -> bool:
    return threading.current_thread() is threading.main_thread()


def _file_key(spec: str) -> tuple:
    path = spec.partition("#")[0] if "#" in spec and not os.path.exists(spec) else spec
    try:
        st = os.stat(path)
        return (spec, st.st_mtime_ns, st.st_size)
    except OSError:
        return (spec, 0, 0)


def _cached(cache: OrderedDict, size: int, spec: str, load):
    key = _file_key(spec)
    if key not in cache:
        cache[key] = load(spec)
        _process["loads"] += 1
        while len(cache) > size:
            cache.popitem(last=False)
    cache.move_to_end(key)
    return cache[key]


def _target(spec: str):
    """A fresh copy of the target (binding mutates it); each worker loads a file once."""
    return copy.deepcopy(_cached(_targets, TARGET_CACHE_SIZE, spec, load_target))


def _motion(spec: str):
    """The motion, loaded once per worker (binding only reads it)."""
    return _cached(_motions, MOTION_CACHE_SIZE, spec, load_stream)


def files_loaded() -> int:
    """How many target and motion files this process has loaded (each once while cached)."""
    return _process["loads"]


class WarmKernels(WorkerPlugin):
    """A Dask worker plugin (``client.register_plugin``) that warms the kernels on every worker
    of a cluster, those that join later included: an existing cluster whose workers were not
    started with ``--preload animesh.app.batch.task``."""

    name = "animesh-warm-kernels"
    idempotent = True  # registered again by the next batch: a worker that has it keeps it

    def setup(self, worker=None) -> None:
        warm_process()


def _bindings(pair: dict, character, clip):
    if pair.get("match") is not None:
        view = view_options(SimpleNamespace(**pair["match_view"]), character) if pair.get("match_view") else {}
        return match_pairs_for_replay(clip, character, int(pair["match"]), "stop", **view)
    try:
        return resolve_pairs(character, clip, [parse_bind(b) for b in pair.get("binds") or []])
    except UserError as e:  # say it in the batch's own terms
        batch_terms = str(e).replace("give --bind SRC=TGT", "give it an entry in --bind-file, or --match K")
        raise UserError(batch_terms) from None


def _scratch() -> str:
    """This process's own folder for the exporters' files, never the batch's output folder."""
    if _process["scratch"] is None or not os.path.isdir(_process["scratch"]):
        _process["scratch"] = tempfile.mkdtemp(prefix="animesh-batch-worker-")
    return _process["scratch"]


def _exported(write) -> bytes:
    """The bytes an exporter writes to a path, through a file in :func:`_scratch`."""
    fd, tmp = tempfile.mkstemp(suffix=".tmp", dir=_scratch())
    os.close(fd)
    try:
        write(tmp)
        with open(tmp, "rb") as fh:
            return fh.read()
    finally:
        os.unlink(tmp)


def _output_bytes(fmt: str, write) -> bytes:
    """What ``write`` (a path or, for npz, a binary file) writes, as bytes."""
    if fmt == "npz":
        buf = io.BytesIO()
        write(buf)
        return buf.getvalue()
    return _exported(write)


def _staged(stage: dict, fmt: str, data: bytes) -> str:
    """The path of a hidden file in the batch's staging folder holding ``data``. Only this
    creates anything there, and only inside a folder that exists: a task the batch cancelled
    (the folder removed under it) fails here instead of making the folder again (the
    exporters' own writes make a missing folder)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{fmt}.", suffix=".tmp", dir=stage["dir"])
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
    except BaseException:
        os.unlink(tmp)
        raise
    return tmp


def _write_npz(dest, **arrays) -> None:
    """``np.savez`` into a binary file or onto a path as given (numpy would add ``.npz`` to it)."""
    if isinstance(dest, (str, os.PathLike)):
        with open(dest, "wb") as fh:
            np.savez(fh, **arrays)
    else:
        np.savez(dest, **arrays)


def _writers(pair: dict, character, res: dict, names: list[str]) -> dict:
    """{format: write(path)} for every format the pair asks for."""
    writers = {}
    times, wp, wr = res["times"], res["world_positions"], res["world_rotations"]
    poses = None
    for fmt in pair["formats"]:
        if fmt == "npz":  # the layout of `animesh replay --out` (app.replay.save_poses)
            writers[fmt] = lambda dest: _write_npz(dest, times=np.asarray(times), joint_names=np.array(names, dtype=str),
                                                   world_positions=wp, world_rotations=wr)
            continue
        if poses is None:  # what FK composed: local rotations, and the skeleton's offsets
            sk = character.skeleton
            trans = root_translations(character, times)
            poses = SampledPoses(times, local_rotations(sk.parent, wr),
                                 np.broadcast_to(sk.offset, (len(times),) + sk.offset.shape)
                                 if trans is None else trans)
        if fmt == "glb":
            writers[fmt] = lambda dest, poses=poses: export_glb(dest, character, poses, fps=pair["fps"],
                                                                name=pair["motion_name"])
        else:
            writers[fmt] = lambda dest, poses=poses: export_bvh(dest, character, poses, fps=pair["fps"])
    return writers


def _outputs(pair: dict, character, res: dict, names: list[str]) -> tuple[dict, dict]:
    """({format: bytes}, {format: staged path}): every output written into the batch's staging
    folder when this process sees it, else its bytes (an output that could not be staged, the
    disk full say, falls back to bytes with the rest: the client then reports the fault)."""
    files = {fmt: _output_bytes(fmt, write) for fmt, write in _writers(pair, character, res, names).items()}
    staged: dict[str, str] = {}
    if stage_visible(pair.get("stage")):
        try:
            for fmt, data in files.items():
                staged[fmt] = _staged(pair["stage"], fmt, data)
            return {}, staged
        except OSError:
            discard({"staged": staged})
        except BaseException:  # the pair fails: it leaves nothing staged
            discard({"staged": staged})
            raise
    return files, {}


def _one_line(e: BaseException) -> str:
    return (str(e).splitlines() or [""])[0]


def _log_run(what: str, key: str) -> None:
    path = os.environ.get(RUN_LOG_ENV)
    if not path:
        return
    line = f"{what} {key} {os.getpid()}\n".encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)  # one write per line: lines never interleave
    try:
        os.write(fd, line)
    finally:
        os.close(fd)


def replay_options(pair: dict) -> dict:
    """The keyword arguments of ``replay_batch`` that come from the pair's settings."""
    return {"dt": pair["dt"], "root_motion": pair.get("root_motion")}


def run_pair(pair: dict) -> dict:
    """Run one pair; returns {"row", "files": {format: bytes}, "staged": {format: path of the
    file written in the batch's staging folder, ``pair["stage"]``, when this process sees it},
    "poses": {"world_positions" (T, J, 3) float64, "world_rotations" (T, J, 4) float64 (x, y, z,
    w)} when ``pair["keep_poses"]`` and no npz was staged (the client then reads them from it),
    else None}. No output is put in its place: :func:`animesh.app.batch.outputs.write_pair` does
    that (a failed pair stages nothing).

    row: key, target, motion, motion_file, target_file, status ("ok" / "failed"), error (one
    line or None), frames, ticks, duration (s), poses_sha256, joint_names, target_size (the
    diagonal of the target's rest pose box, its units), warnings, bindings, seconds (this pair's
    own wall time on the worker; cpu_seconds, its process CPU time: less than seconds when the
    worker waited for a core), setup_seconds and kernels_compiled (the process's first pair only:
    numba's cache loaded, kernels compiled because the cache lacked them), worker (host:pid),
    input_sha256. The client adds outputs and finished_at when it has written them."""
    setup = _first_setup()
    t0, c0 = time.perf_counter(), time.process_time()
    row = {"key": pair["key"], "target": pair["target_name"], "motion": pair["motion_name"],
           "motion_file": pair["motion"], "target_file": pair["target"], "status": "failed", "error": None,
           "frames": None, "ticks": None, "duration": None, "poses_sha256": None, "joint_names": None,
           "target_size": None, "warnings": [], "bindings": [], "outputs": [], "seconds": None,
           "cpu_seconds": None, "setup_seconds": setup["setup_seconds"] if setup else 0.0,
           "kernels_compiled": setup["kernels_compiled"] if setup else None,
           "worker": f"{socket.gethostname()}:{os.getpid()}", "input_sha256": pair["input_sha256"]}
    files, staged, poses = {}, {}, None
    _log_run("start", pair["key"])
    try:
        character = _target(pair["target"])
        clip = _motion(pair["motion"])
        pairs = _bindings(pair, character, clip)
        character.tracks = list(character.tracks)
        res, _ = replay_batch(character, clip, pairs, **replay_options(pair))
        names = [str(n) for n in res["joint_names"]]
        row.update(status="ok", frames=int(clip.frame_count), ticks=len(res["times"]),
                   duration=round(float(res["times"][-1]) if len(res["times"]) else 0.0, 6),
                   poses_sha256=poses_digest(res["times"], names, res["world_positions"], res["world_rotations"]),
                   joint_names=names, target_size=character.skeleton.size(),
                   warnings=list(clip.warnings) + list(character.meta.get("warnings", [])),
                   bindings=[f"{','.join(s)}={','.join(t)}" for s, t in pairs])
        files, staged = _outputs(pair, character, res, names)
        if pair.get("keep_poses") and not ("npz" in staged):  # else the client reads them from the npz
            poses = {"world_positions": np.asarray(res["world_positions"], np.float64),
                     "world_rotations": np.asarray(res["world_rotations"], np.float64)}
    except UserError as e:
        row.update(status="failed", error=_one_line(e))
        discard({"staged": staged})
        files, staged, poses = {}, {}, None
    except Exception as e:  # noqa: BLE001 (a bug, or a file our readers do not expect: one row, not a stopped batch)
        row.update(status="failed", error=f"internal error: {type(e).__name__}: {_one_line(e)}")
        discard({"staged": staged})
        files, staged, poses = {}, {}, None
    row["seconds"] = round(time.perf_counter() - t0, 6)
    row["cpu_seconds"] = round(time.process_time() - c0, 6)  # below seconds: the worker waited for a core
    _log_run("end", pair["key"])
    return {"row": row, "files": files, "staged": staged, "poses": poses}
