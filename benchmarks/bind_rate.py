"""How many (motion file, character) pairs bind with ``--match K``: every BVH file the project
ships (and the shared real-motion folder, where it exists) onto every character, for K = 0 and 1.

Each pair goes the way ``animesh retarget --match K`` goes: the K-th candidate's chains, then
the binding. Prints one line per failing pair and the success rate per K.

    .venv/bin/python -m animesh.benchmarks.bind_rate [--match 0,1] [--bvh-targets] [--json]
"""
from __future__ import annotations

import argparse
import glob
import json
import os

from animesh.engine.errors import UserError
from animesh.scenes.loaders import load_stream, load_target
from animesh.systems.matching.ranking import match_pairs_for_replay
from animesh.systems.retarget.chains import bind_clip_chains

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The real motion beside the checkout (shared/assets, where the workplace lays it), if present.
SHARED = os.environ.get("ANIMESH_SHARED_ASSETS", os.path.join(os.path.dirname(HERE), "shared", "assets"))


def motion_files() -> list[str]:
    """Every distinct BVH file (by name) in tests/data and the shared folder, and the glTF
    animation files the project ships (a Fox walk, a Mixamo-rigged humanoid's clip)."""
    seen: dict[str, str] = {}
    for folder in (os.path.join(HERE, "tests", "data"), os.path.join(SHARED, "bvh")):
        for p in sorted(glob.glob(os.path.join(folder, "*.bvh"))):
            seen.setdefault(os.path.basename(p), p)
    anims = sorted(glob.glob(os.path.join(HERE, "tests", "data", "animation", "*.glb")))
    return sorted(seen.values()) + anims


def characters(bvh_targets: bool = False) -> list[str]:
    """The squid and every skinned glTF character found (the Fox, the Mixamo-rigged humanoid, and
    CesiumMan, Xbot or Playbot where a copy exists); with ``bvh_targets`` also two BVH skeletons
    as game-rig-like humanoid targets."""
    out = ["squid"]
    for folder in (os.path.join(HERE, "tests", "data", "gltf"), os.path.join(HERE, "tests", "data", "animation"),
                   os.path.join(SHARED, "gltf")):
        for name in ("Fox.glb", "CesiumMan.glb", "Xbot.glb", "Playbot.glb", "mixamo_freebvh_animation.glb"):
            p = os.path.join(folder, name)
            if os.path.isfile(p) and not any(os.path.basename(o) == name for o in out):
                out.append(p)
    for name in ("pybvh_standard_skeleton.bvh", "dme_rest.bvh") if bvh_targets else ():
        out.append(os.path.join(HERE, "tests", "data", name))
    return out


def try_pair(stream: str, target: str, k: int) -> str | None:
    """None when the pair binds, else the one-line reason."""
    try:
        clip = load_stream(stream)
        character = load_target(target)
        pairs = match_pairs_for_replay(clip, character, k)
        bind_clip_chains(character, clip, pairs)
    except (UserError, ValueError) as e:
        return str(e).splitlines()[0]
    return None


def run(ks=(0, 1), bvh_targets: bool = False) -> dict:
    streams, targets = motion_files(), characters(bvh_targets)
    out = {"streams": len(streams), "targets": [os.path.basename(t) for t in targets], "rates": {}, "failures": []}
    for k in ks:
        ok = 0
        for s in streams:
            for t in targets:
                why = try_pair(s, t, k)
                if why is None:
                    ok += 1
                else:
                    out["failures"].append({"match": k, "stream": os.path.basename(s),
                                            "target": os.path.basename(t), "why": why})
        total = len(streams) * len(targets)
        out["rates"][str(k)] = {"bound": ok, "pairs": total, "rate": round(ok / max(total, 1), 4)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--match", default="0,1", help="comma-separated K values (default 0,1)")
    ap.add_argument("--bvh-targets", action="store_true", help="also onto two BVH humanoid skeletons")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    res = run(tuple(int(x) for x in a.match.split(",")), a.bvh_targets)
    if a.json:
        print(json.dumps(res))
        return
    for f in res["failures"]:
        print(f"--match {f['match']}  {f['stream']} -> {f['target']}: {f['why']}")
    for k, r in res["rates"].items():
        print(f"--match {k}: {r['bound']} of {r['pairs']} pairs bind ({r['rate']:.1%}); "
              f"{res['streams']} motion files onto {', '.join(res['targets'])}")


if __name__ == "__main__":
    main()
