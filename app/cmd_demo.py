"""``animesh demo``: the squid driven by the built-in walk, in a window or as a GIF."""
from __future__ import annotations

import dataclasses
import os
import time

import numpy as np

from animesh.app import argtypes, demo_matching
from animesh.app.camera_control import CameraControl
from animesh.app.demo_output import budget_line, parse_size, process_age, telemetry_text, write_outputs
from animesh.app.gif import contact_sheet, write_gif, write_png
from animesh.app.replay import resolve_pairs
from animesh.app.session.live import live_session
from animesh.app.vmc_out import VmcOut, parse_address
from animesh.devices.clip_source import ClipSource
from animesh.devices.joint_sets import arm_chains
from animesh.devices.routes import open_engine_source, open_route
from animesh.engine.clock import RealtimeDriver
from animesh.engine.errors import UserError
from animesh.engine.jit import prepare, warm_in_background
from animesh.scenes.loaders import load_stream
from animesh.scenes.scene_cache import squid
from animesh.systems.layout import skinned_mesh
from animesh.systems.match_system import KERNELS
from animesh.systems.matching.ranking import match_pairs_for_replay
from animesh.systems.puppet import CPU_SKIN, frame_kernels
from animesh.systems.render.renderer import Camera, Renderer, display_available

TEXT_REFRESH_S = 0.25


def add_arguments(p) -> None:
    p.add_argument("--headless", action="store_true", help="render offscreen and write DIR/demo.gif")
    p.add_argument("--seconds", type=argtypes.finite_float(0, 3600, wall_clock=True), default=None,
                   help="how long to run, up to 3600 (default 4, with --matching 5; window: until closed if 0)")
    p.add_argument("--out", default="out", metavar="DIR", type=argtypes.output_dir(writes=("demo.gif", "demo.png", "telemetry.json")),
                   help="where the GIF and telemetry go (default ./out)")
    p.add_argument("--fps", type=argtypes.finite_float(1, 120), default=30.0,
                   help="frames per second of the GIF, 1 to 120 (default 30)")
    p.add_argument("--size", default="480x360", type=argtypes.image_size(),
                   help=f"image size WxH, 64x48 to {argtypes.MAX_SIDE}x{argtypes.MAX_SIDE} (default 480x360)")
    p.add_argument("--stream", default="walk", type=argtypes.input_spec("stream", argtypes.STREAM_NAMES),
                   help="the motion (default: the built-in CMU walk)")
    p.add_argument("--device", default=None, metavar="ROUTE", type=argtypes.route(),
                   help="drive the squid from a live device route instead")
    p.add_argument("--port", type=argtypes.port(), default=None,
                   help="with --device: the port to listen on (default: the route's)")
    p.add_argument("--listen", default="127.0.0.1", metavar="HOST", type=argtypes.host(),
                   help="with --device: the address listeners bind (default 127.0.0.1)")
    p.add_argument("--vertices", type=argtypes.integer(2000, 200000), default=24000,
                   help="squid mesh resolution, 2000 to 200000 (default 24000)")
    p.add_argument("--skeleton", choices=("bound", "all", "none"), default="bound",
                   help="skeleton drawn over the mesh: the driven chains (default), every bone, or none")
    p.add_argument("--no-mirror", dest="mirror", action="store_false", default=None,
                   help="with --match/--matching: compare the source as the camera sees it, not as in a mirror")
    p.add_argument("--camera-device", metavar="ROUTE", default=None, type=argtypes.route(),
                   help="orbit and zoom the camera with a six-axis controller (spacemouse, hid:MAPPING.json)")
    p.add_argument("--vmc-out", metavar="HOST:PORT", default=None, type=argtypes.host_port(),
                   help="also send the puppet's pose as VMC (OSC over UDP) to HOST:PORT every frame")
    p.add_argument("--no-overlay", dest="overlay", action="store_false",
                   help="leave the telemetry line off the frames (GIF and window)")
    p.add_argument("--rest", choices=("zero", "first"), default="zero",
                   help="the source's rest pose: its zero-rotation pose (default; a BVH's OFFSETs) or its first frame")
    p.add_argument("--match", type=argtypes.integer(0, 9999), default=None, metavar="K",
                   help="bind the K-th match candidate of the stream's frame 1 (frame 0 of a CMU walk is "
                        "its T-pose) instead of the default bindings")
    p.add_argument("--matching", action="store_true",
                   help="pose to choose: match the performer's pose live, highlight the candidate part, "
                        "cycle (N / P), select (Enter) to drive it, M to match again; headless, a scripted performer "
                        "does it and DIR/matching.gif is written")
    p.add_argument("--script", action="store_true",
                   help="with --matching in a window: the scripted performer presses the keys")










def overlay_subset(skeleton, pairs, mode: str):
    """Joint indices to draw and their parents remapped into the subset (-1 where outside)."""
    if mode == "none":
        return np.zeros(0, np.int64), np.zeros(0, np.int16)
    if mode == "all":
        return np.arange(skeleton.joint_count), skeleton.parent.copy()
    keep = set()
    for _, tgt in pairs:
        idx = [skeleton.index(n) for n in tgt]
        keep.update(idx)
        if skeleton.parent[idx[0]] >= 0:
            keep.add(int(skeleton.parent[idx[0]]))
    sel = np.array(sorted(keep), np.int64)
    where = {int(j): i for i, j in enumerate(sel)}
    parents = np.array([where.get(int(skeleton.parent[j]), -1) for j in sel], np.int16)
    return sel, parents


def _source(args, clip):
    if args.device:
        return open_engine_source(args.device, port=args.port, listen=args.listen)
    return ClipSource(clip, loop=True, lookahead=True)


def _device_pairs(character, args, source):
    """(source chain, squid tentacle chain) pairs: the scene's own for this route if it has
    them, else the route's arm-like chains onto the default bindings' target chains."""
    binds = character.meta.get("device_binds", {})
    if args.device in binds:
        return binds[args.device]
    found = arm_chains(source.topology)
    if not found:
        raise UserError(f"--device {args.device}: no arm-like chains among its joints")
    left, right = found[0]
    targets = [t for _, t in character.default_binds]
    return [(left, targets[0]), (right, targets[1])][:len(targets)]


def _run_matching(args) -> int:
    if args.match is not None:
        raise UserError("--matching chooses the part live; it cannot be used with --match")
    clip = None if args.device else demo_matching.trimmed_clip(load_stream(args.stream))
    return demo_matching.run(args, _source(args, clip), args.seconds)


def run(args) -> int:

    width, height = parse_size(args.size)
    if args.seconds is None:
        args.seconds = 5.0 if args.matching else 4.0
    if args.seconds < 0 or args.fps <= 0:
        raise UserError("--seconds must be ≥ 0 and --fps > 0")
    if args.headless or not display_available()[0]:  # the GIF's frames are all held until written
        argtypes.check_budget(max(round(args.seconds * args.fps), 30), width * height * 3, argtypes.MAX_FRAME_BYTES,
                              "--seconds × --fps frames of --size pixels × 3 bytes",
                              "a shorter, slower or smaller GIF")
    if args.matching:
        return _run_matching(args)
    vmc_address = parse_address(args.vmc_out) if args.vmc_out else None
    character = squid(args.vertices)
    clip = None if args.device else load_stream(args.stream)
    if clip is not None and args.stream == "walk" and clip.frame_count > 1:
        # The built-in CMU take opens on its T-pose calibration frame: looping the demo would
        # flash it every 4.4 s. The rest pose stays the BVH's zero pose.
        clip = clip.from_frame(1)
    source = _source(args, clip)
    pairs = _device_pairs(character, args, source) if args.device else resolve_pairs(character, clip, [])
    has_display, _ = display_available()
    headless = args.headless or not has_display
    # The GIF is made offline: multisampled whatever the renderer. A window antialiases as its
    # renderer affords (not at all on software GL) and skins on the GPU, so only the joint
    # matrices go to GL each frame.
    renderer = Renderer(width, height, headless=True if headless else None, antialias="msaa" if headless else "auto")
    gpu_skin = renderer.available and not headless
    # Only what this command calls up to and in its frames is compiled (or loaded) before the first.
    kernels = frame_kernels([character], [source], cpu_skin=not gpu_skin)
    if args.match is not None:
        kernels += list(KERNELS)
    warm = prepare(kernels, verbose=getattr(args, "verbose", False))
    if args.match is not None:
        if args.device:
            source.close()
            raise UserError("--match ranks a recorded --stream; it cannot be used with --device")
        pairs = match_pairs_for_replay(clip, character, args.match, frame=0, mirror=args.mirror)
        print(f"--match {args.match} chose: " + "; ".join(f"{s[0]}..{s[-1]} -> {t[0]}..{t[-1]}" for s, t in pairs))
    session = live_session(character, source, pairs, rest="first" if args.rest == "first" else "auto")
    world, loop, ce = session.world, session.loop, session.ce
    vmc = None
    if vmc_address is not None:
        vmc = VmcOut(world, ce, *vmc_address)
        loop.schedule.add(vmc, "render", name="vmc_out")
    cam = character.meta.get("show_camera", character.meta.get("camera", {}))
    camera = Camera(eye=cam.get("eye", (0, 0.2, 4.5)), target=cam.get("target", (0, 0.2, 0)),
                    up=cam.get("up", (0, 1, 0)), aspect=width / height)
    camera_control = None
    if args.camera_device:
        camera_control = CameraControl(open_route(args.camera_device))
    world.insert_resource(CPU_SKIN, not gpu_skin)
    joints = world.table("joints")
    rows = joints.rows(ce)
    overlay, parents = overlay_subset(character.skeleton, pairs, args.skeleton)
    skin = character.skin
    tel = loop.schedule.telemetry

    text_at = [-1.0, None]  # engine time and text of the telemetry line shown

    def draw():
        nonlocal camera
        if camera_control is not None:
            camera = camera_control.update(camera, 1.0 / args.fps)
        text = None
        if args.overlay:
            # A window refreshes the line four times a second (readable, and its image is made
            # once for several frames); a GIF frame carries its own time.
            if headless or loop.clock.time - text_at[0] >= TEXT_REFRESH_S or text_at[1] is None:
                text_at[:] = [loop.clock.time, telemetry_text(tel, loop.clock.time)]
            text = text_at[1]
        t0 = time.perf_counter()
        shown = joints.columns["display_pos"][rows][overlay]
        if gpu_skin:
            img = renderer.render_skinned(skin, joints.columns["skin_matrix"][rows], shown, parents, camera,
                                          colors=skin.colors, readback=False, overlay_scale=0.45, text=text)
        else:
            verts, norms = skinned_mesh(world, ce)
            img = renderer.render(verts, norms, skin.triangles, shown, parents, camera, colors=skin.colors,
                                  readback=headless, overlay_scale=0.45, text=text)
        tel.record("render", time.perf_counter() - t0)
        return img

    first_frame_s = None
    if headless:
        os.makedirs(args.out, exist_ok=True)
        n = max(int(round(args.seconds * args.fps)), 30)
        frames = []
        start = time.perf_counter()
        for i in range(n):
            if args.device:  # a live device runs in real time: one GIF frame per 1/fps s
                time.sleep(max(start + i / args.fps - time.perf_counter(), 0.0))
            session.frame(0.0 if i == 0 else 1.0 / args.fps, draw=True)
            frames.append(draw())
            if first_frame_s is None:
                first_frame_s = process_age()
        gif = write_gif(os.path.join(args.out, "demo.gif"), frames, fps=args.fps)
        still = write_png(os.path.join(args.out, "demo.png"),
                          contact_sheet(frames[:: max(len(frames) // 8, 1)][:8], cols=4))
    else:
        renderer.open_window("animesh — squid")
        driver = RealtimeDriver(session, fps=args.fps)

        def on_frame(w):
            nonlocal first_frame_s
            draw()
            renderer.present()
            if first_frame_s is None:
                first_frame_s = process_age()
                warm_in_background()  # the kernels no frame of this demo calls, off the hot path
            return not renderer.has_exit
        driver.run(seconds=args.seconds or None, on_frame=on_frame)
        gif = still = None
    st = dataclasses.replace(source.status)  # as the show ended, not "closed"
    source.close()
    if camera_control is not None:
        cs = camera_control.source.status
        if cs.state != "live":
            print(f"camera device {args.camera_device}: {cs.state} ({cs.reason or 'no data'}); the camera stayed put")
        camera_control.source.close()
    if vmc is not None:
        vmc.close()
    summary = tel.summary()
    out = {"backend": renderer.backend, "gl": renderer.gl_info(), "frames_rendered": tel.summary()["systems"].get("render", {}).get("n"),
           "first_frame_s": round(first_frame_s or 0.0, 3), "jit_warmup_s": {k: round(v, 4) for k, v in warm.items()},
           "vertices": skin.vertex_count, "joints": character.skeleton.joint_count,
           "bindings": [{"source": s, "target": t} for s, t in pairs], "telemetry": summary,
           "source": {"name": getattr(source, "name", ""), "state": st.state, "frames": st.frames, "dropped": st.dropped,
                      "faults": st.faults, "reason": st.reason, "last_fault": st.last_fault}}
    if vmc is not None:
        out["vmc_out"] = {"address": list(vmc.sender.address), "bundles": vmc.sender.sent, "errors": vmc.errors,
                          "last_error": vmc.last_error, "all_bones": vmc.sender.all_bones}
    write_outputs(args.out, out, gif, still, len(frames) if headless else 0, width, height)
    tick = summary["systems"]
    print(f"first frame after {out['first_frame_s']:.2f} s; render p50 {tick.get('render', {}).get('p50_ms')} ms; "
          f"skin p50 {tick.get('skin', {}).get('p50_ms')} ms")
    over = budget_line(summary)
    if over:
        print(over)
    return 0
