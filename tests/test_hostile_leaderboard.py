"""Hostile leaderboard caches and killed runs: records validated on read, strict JSON out,
workers that die with their parent, temp folders of killed runs cleaned up."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from hostile import ROOT
from test_leaderboard import SMALL, _calls, fake_fly

from cdeform_env.common.atomic import process_alive, remove_stale_temps
from cdeform_env.leaderboard import run_leaderboard
from cdeform_env.leaderboard.cache import _sha256_json


def _strict(text: str) -> object:
    def refuse(token: str) -> None:
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def _run(out: Path) -> dict:
    return run_leaderboard(["pid"], SMALL[:1], out_dir=out, fly_fn=fake_fly, progress=False)


def _resign(rec: dict) -> dict:
    """The record with its digest recomputed (an editor who knows the format)."""
    rec = {k: v for k, v in rec.items() if k != "digest"}
    return {**rec, "digest": _sha256_json(rec)}


EDITS = {
    "rms edited": (
        lambda r: {**r, "metrics": {**r["metrics"], "rms_tracking_error": 1e-4}},
        "digest",
    ),
    "collisions -5": (
        lambda r: _resign({**r, "metrics": {**r["metrics"], "collisions": -5}}),
        "collisions",
    ),
    "rms NaN": (
        lambda r: {**r, "metrics": {**r["metrics"], "rms_tracking_error": float("nan")}},
        "finite",
    ),
    "inf inside": (
        lambda r: {**r, "metrics": {**r["metrics"], "x": [1.0, float("inf")]}},
        "metrics.x[1]",
    ),
    "share > 1": (
        lambda r: _resign({**r, "metrics": {**r["metrics"], "fraction_outside_delta": 7}}),
        "share",
    ),
    "seed str": (lambda r: {**r, "seed": "0"}, "seed is '0'"),
    "overrides list": (lambda r: {**r, "overrides": []}, "overrides"),
    "other version": (lambda r: _resign({**r, "code_version": "0.0+x"}), "code version"),
    "other seed": (lambda r: _resign({**r, "seed": 5}), "hash to its key"),
    "no digest": (lambda r: {k: v for k, v in r.items() if k != "digest"}, "digest"),
    "deep": (lambda r: "[" * 100_000 + "]" * 100_000, "not JSON"),
}


@pytest.mark.parametrize("edit", sorted(EDITS))
def test_untrusted_records_are_flown_again_naming_the_file(tmp_path, edit):
    out = tmp_path / "lb"
    good = _run(out)
    (path,) = (out / "cache").glob("*.json")
    text = path.read_text()
    change, fragment = EDITS[edit]
    bad = change(json.loads(text))
    path.write_text(bad if isinstance(bad, str) else json.dumps(bad))
    with pytest.warns(RuntimeWarning, match=rf"leaderboard cache {path}") as caught:
        again = _run(out)
    assert any(fragment in str(w.message) for w in caught), [str(w.message) for w in caught]
    assert again["stats"] == {"flown": 1, "cached": 0} and len(_calls(out)) == 2
    assert again["entries"] == good["entries"]
    assert path.read_text() == text  # replaced by the new flight's record
    _strict((out / "leaderboard.json").read_text())


def test_no_nan_in_leaderboard_json(tmp_path):
    def nan_fly(*args):
        return {**fake_fly(*args), "rms_tracking_error": float("nan"), "extra": float("inf")}

    out = tmp_path / "lb"
    run_leaderboard(["pid"], SMALL[:1], out_dir=out, fly_fn=nan_fly, progress=False)
    board = _strict((out / "leaderboard.json").read_text())
    assert board["entries"][0]["metrics"]["rms_tracking_error"] is None
    (cache,) = (out / "cache").glob("*.json")
    _strict(cache.read_text())


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temp_folders_of_killed_runs_are_removed(tmp_path):
    out = tmp_path / "lb"
    _run(out)
    dead = _dead_pid()
    entries = out / "entries" / "pid"
    stale_dir = entries / f".a-s0.tmp-{dead}-x1y2"
    stale_dir.mkdir()
    (stale_dir / "metrics.json").write_text("{}")
    stale_file = out / "cache" / f".k.json.tmp-{dead}-abc.tmp"
    stale_file.write_text("{")
    old_unmarked = entries / ".a-s0.tmp-oldstyle"
    old_unmarked.mkdir()
    os.utime(old_unmarked, (time.time() - 7200, time.time() - 7200))
    live = entries / f".a-s0.tmp-{os.getpid()}-live"
    live.mkdir()
    _run(out)
    assert not stale_dir.exists() and not stale_file.exists() and not old_unmarked.exists()
    assert live.exists()  # a live writer's work is kept
    assert remove_stale_temps(tmp_path / "nowhere") == []


SLOW = """
import os, time
from pathlib import Path

def slow_fly(controller, scenario, overrides, env_options, seed, out_dir):
    Path(os.environ["PIDS_DIR"], str(os.getpid())).write_text("")
    time.sleep(120)
    return {}
"""


def test_workers_die_with_a_killed_parent(tmp_path):
    (tmp_path / "slowfly.py").write_text(SLOW)
    pids = tmp_path / "pids"
    pids.mkdir()
    parent_code = textwrap.dedent(
        f"""
        from slowfly import slow_fly
        from cdeform_env.leaderboard import SuiteEntry, run_leaderboard
        run_leaderboard(["a", "b"], [SuiteEntry("x", "paper-2d")], jobs=2,
                        out_dir={str(tmp_path / "lb")!r}, fly_fn=slow_fly, progress=False)
        """
    )
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ROOT}", "PIDS_DIR": str(pids)}
    parent = subprocess.Popen([sys.executable, "-c", parent_code], env=env, cwd=tmp_path)
    try:
        deadline = time.monotonic() + 90
        while len(list(pids.iterdir())) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = [int(p.name) for p in pids.iterdir()]
        assert len(workers) == 2, "the workers did not start"
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=10)
        deadline = time.monotonic() + 10
        while any(process_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        alive = [w for w in workers if process_alive(w)]
        for w in alive:  # do not leave them behind even when the test fails
            os.kill(w, signal.SIGKILL)
        assert alive == []
    finally:
        if parent.poll() is None:
            parent.kill()
