"""Write the golden outputs once: ``tests/golden/leap_wave.mcap`` (the fixed recording input) if
it is missing, ``tests/golden/golden.json`` (each case's ticks, joint names, body size and
poses_sha256) and ``tests/golden/golden_poses.npz`` (each case's joint positions and rotations at
every tick; the cases are in tests/support/golden_cases.py, the format and the tolerance in
animesh.scenes.golden).

    .venv/bin/python tests/golden/make_golden.py            # after a change in numerics was approved

A changed golden.json shows up in the diff of the commit that changed the numbers."""
from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from support.golden_cases import CASES, GOLDEN, GOLDEN_POSES, RECORDING, make_recording, run_case  # noqa: E402

from animesh.scenes.golden import save_cases  # noqa: E402


def main() -> int:
    if not RECORDING.exists():
        make_recording()
    runs = {name: run_case(name) for name in CASES}
    save_cases(GOLDEN_POSES, {name: (r.pop("positions"), r.pop("rotations"), r["body_size"]) for name, r in runs.items()})
    doc = {"animesh_golden": 2, "written_on": f"{platform.machine()} {platform.processor() or platform.system()}",
           "cases": runs}
    GOLDEN.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"wrote {GOLDEN} and {GOLDEN_POSES.name} ({GOLDEN_POSES.stat().st_size / 1e6:.2f} MB): {len(runs)} cases")
    return 0


if __name__ == "__main__":
    sys.exit(main())
