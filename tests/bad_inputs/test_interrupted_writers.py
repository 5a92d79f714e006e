"""kill -9 at any moment of a writer (synth, layers, transfer, mesh, animate) leaves the old output
or none, never a mix; the next run (or --resume, for animate) completes it, equal to an
uninterrupted run, and leaves no temporary behind. (reconstruct's kill and resume is
EndToEnd.SynthReconstructEvaluateAndResume.)

Run: DAMA_EXECUTABLE=build/apps/dama/dama python3 -m pytest tests/bad_inputs/test_interrupted_writers.py
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from test_bad_inputs import DAMA, dama, tree_digest

KILL_FRACTIONS = (0.2, 0.45, 0.7)  # of an uninterrupted run's wall time


@pytest.fixture(scope="module")
def avatar(tmp_path_factory):
    """A tiny avatar with garment layers (the `test` preset on a 24² subject)."""
    root = tmp_path_factory.mktemp("writers")
    r = dama("synth", "--subject", 0, "--res", 24, "--train-views", 2, "--test-views", 1,
             "--samples", 64, "--supersample", 1, "--body-faces", 2000, "--out", root / "data")
    assert r.returncode == 0, r.stderr
    r = dama("reconstruct", "--preset", "test", "--data", root / "data", "--out", root / "avatar",
             timeout=600)
    assert r.returncode == 0, r.stderr
    return root / "avatar"


def content_digest(folder):
    """Every file under `folder` by name and content; JSON reports without their timings."""
    def content(name, data):
        if not name.endswith(".json"):
            return data
        return json.dumps(without_timings(json.loads(data)), sort_keys=True).encode()
    return tree_digest(folder, content)


def without_timings(value):
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def temporaries(folder):
    return [os.path.join(root, n) for root, dirs, files in os.walk(folder)
            for n in dirs + files if ".tmp." in n]


def run_and_kill_after(args, seconds):
    p = subprocess.Popen([DAMA, "--quiet", *map(str, args)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    try:
        p.wait(timeout=seconds)
        return False  # finished before the kill
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
        p.wait()
        return True


def timed_reference(args, out):
    start = time.monotonic()
    r = dama(*args, timeout=600)
    assert r.returncode == 0, r.stderr
    return time.monotonic() - start, content_digest(out)


def expect_old_or_none_then_complete(work, args, out, make_old=None):
    """Kills `args` at several moments of its run, each time over the folder `make_old(out)` writes
    (or none). After each kill `out` holds the old output (or none) or the complete new one; a
    rerun then completes it. Nothing temporary stays anywhere under `work`."""
    seconds, new = timed_reference(args, out)
    kills = 0
    for fraction in KILL_FRACTIONS:
        shutil.rmtree(out)
        old = None
        if make_old:
            make_old(out)
            old = content_digest(out)
        kills += run_and_kill_after(args, seconds * fraction)
        state = content_digest(out) if os.path.exists(out) else None
        assert state in (old, new), f"killed at {fraction:.0%}: a mix of old and new in {out}"
        if state != new:
            r = dama(*args, timeout=600)
            assert r.returncode == 0, r.stderr
        assert content_digest(out) == new, f"after the kill at {fraction:.0%} and the rerun"
        assert temporaries(work) == [], f"left behind after the kill at {fraction:.0%}"
    assert kills >= 2, "the command finished before most kills: nothing was interrupted"


def test_synth_over_an_old_dataset(tmp_path):
    out = tmp_path / "data"
    args = ["synth", "--subject", 0, "--res", 32, "--train-views", 3, "--test-views", 2,
            "--samples", 500, "--body-faces", 12000, "--overwrite", "--out", out]

    def make_old(path):
        r = dama(*args[:-2], "--seed", 1, "--out", path)
        assert r.returncode == 0, r.stderr

    expect_old_or_none_then_complete(tmp_path, args, out, make_old)


def test_layers_transfer_and_mesh(avatar, tmp_path):
    without = tmp_path / "without_upper"
    layers = ["layers", "--avatar", avatar, "--out", without, "--remove", "upper"]
    expect_old_or_none_then_complete(tmp_path, layers, without)
    dressed = tmp_path / "dressed"
    expect_old_or_none_then_complete(
        tmp_path, ["transfer", "--from", avatar, "--layer", "upper", "--to", without, "--out",
                   dressed, "--iterations", 20, "--res", 64, "--views", 4], dressed)
    meshes = tmp_path / "meshes"
    expect_old_or_none_then_complete(tmp_path, ["mesh", "--avatar", avatar, "--out", meshes],
                                     meshes)


def test_animate_resumes_after_a_kill(avatar, tmp_path):
    motion = tmp_path / "motion.npz"
    subprocess.run([sys.executable, os.path.join(os.path.dirname(__file__), "..", "..", "scripts",
                                                 "example_motion.py"), str(motion), "--frames", "3"],
                   check=True)
    out = tmp_path / "frames"
    args = ["animate", "--avatar", avatar, "--motion", motion, "--out", out,
            "--res", 48]
    seconds, reference = timed_reference(args, out)
    for fraction in (0.35,):
        shutil.rmtree(out)
        assert run_and_kill_after(args, seconds * fraction), "finished before the kill"
        r = dama(*args, "--resume", timeout=600)
        assert r.returncode == 0, r.stderr
        assert content_digest(out) == reference, f"resumed after the kill at {fraction:.0%}"
        assert temporaries(tmp_path) == []
