"""The batch report files, and a golden file of another kind refused. The golden check on every
tick (what changed is found, and only that) is tests/unit/test_batch_golden.py."""
from __future__ import annotations

import csv
import json

import pytest

from animesh.app.batch import report
from animesh.engine.errors import FormatError


def _row(key, status="ok", sha="a" * 64, error=None):
    target, motion = key.split("/", 1)
    return {"key": key, "target": target, "motion": motion, "status": status, "error": error,
            "frames": 10 if status != "failed" else None, "ticks": 40 if status != "failed" else None,
            "duration": 0.325, "poses_sha256": sha if status != "failed" else None,
            "warnings": ["first warning", "second"], "seconds": 0.5, "setup_seconds": 0.0,
            "worker": "host:1", "motion_file": f"/lib/{motion}.bvh", "target_file": target,
            "outputs": [f"{key}.npz", f"{key}.glb"]}


def test_report_files_hold_one_row_per_pair(tmp_path):
    rows = [_row("squid/walk"), _row("squid/broken", "failed", error="broken.bvh: line 3: expected OFFSET"),
            _row("Fox/walk", "skipped"), _row("Fox/broken", "not-run")]
    doc = report.write_report(tmp_path, rows, {"seconds": 1.5, "workers": 2, "interrupted": False})
    on_disk = json.loads((tmp_path / "report.json").read_text())
    assert on_disk == doc
    assert [on_disk[k] for k in ("pairs", "ok", "failed", "skipped", "not_run")] == [4, 1, 1, 1, 1]
    with open(tmp_path / "report.csv", newline="") as fh:
        lines = list(csv.DictReader(fh))
    assert [r["motion"] for r in lines] == ["walk", "broken", "walk", "broken"]
    assert lines[1]["status"] == "failed" and lines[1]["error"] == "broken.bvh: line 3: expected OFFSET"
    assert lines[0]["warnings"] == "first warning | second" and lines[0]["poses_sha256"] == "a" * 64
    assert lines[1]["poses_sha256"] == "" and lines[0]["frames"] == "10"


def test_a_golden_file_of_another_kind_is_refused(tmp_path):
    (tmp_path / "g.json").write_text(json.dumps({"pairs": {}}))
    with pytest.raises(FormatError, match="not an animesh batch golden file"):
        report.read_golden(tmp_path / "g.json")
