"""One writer per output (granval/claim.py): two writers of one name, started together with varied timing, leave
one whole file and one refusal in one line naming the holder; a claim whose holder is gone is taken over."""
import multiprocessing
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

from granval import claim
from granval.claim import ClaimError, claimed, holder_of, lock_path
from granval.integrity import written_whole
from granval.trajectory import read_trajectory

ROOT = Path(__file__).parents[2]

FORK = multiprocessing.get_context("fork")


def _contender(path, log, barrier, delay, hold, results):
    """Wait for the others, then try to claim `path`; the holder notes when it held it."""
    barrier.wait()
    time.sleep(delay)
    try:
        with claimed(path):
            start = time.monotonic()
            time.sleep(hold)
            end = time.monotonic()
        results.put(("held", os.getpid(), start, end))
    except ClaimError as err:
        results.put(("refused", os.getpid(), str(err), None))
    _leave(results)


def _leave(results):
    """Exit without the parent's clean-up (as a killed writer would), once the queue has sent what was put."""
    results.close()
    results.join_thread()
    os._exit(0)


@pytest.mark.parametrize("rounds", [20, pytest.param(200, marks=pytest.mark.slow)])   # the fast tier: 20
def test_many_racing_claims_are_held_by_one_at_a_time(tmp_path, rounds):
    """Rounds of 4 processes claiming one name within a few ms of each other: the holds never overlap, every
    refusal names a live holder's PID in one line, and nothing is left behind."""
    rng = random.Random(43)
    path = tmp_path / "RUN.h5"
    outcomes = {"held": 0, "refused": 0}
    for trial in range(rounds):
        barrier, results = FORK.Barrier(4), FORK.Queue()
        hold = rng.choice([0.0, 0.001, 0.005, 0.02])
        procs = [FORK.Process(target=_contender, args=(path, None, barrier, rng.uniform(0, 0.01), hold, results))
                 for _ in range(4)]
        for p in procs:
            p.start()
        got = [results.get(timeout=30) for _ in procs]
        for p in procs:
            p.join(timeout=30)
        held = sorted((g for g in got if g[0] == "held"), key=lambda g: g[2])
        refused = [g for g in got if g[0] == "refused"]
        assert held, got                                  # someone always gets it
        for a, b in zip(held, held[1:]):                  # one at a time
            assert a[3] <= b[2], (trial, got)
        pids = {p.pid for p in procs}
        for _, _, message, _ in refused:
            assert "\n" not in message and f"{path} is being written by PID " in message, message
            assert int(message.split("PID ")[1].split()[0]) in pids   # a contender, not a stranger
        outcomes["held"] += len(held)
        outcomes["refused"] += len(refused)
        assert not lock_path(path).exists() and holder_of(path) is None
    print(f"{rounds} rounds of 4 claimants: {outcomes}")
    assert outcomes["refused"] > rounds // 2 and outcomes["held"] >= rounds, outcomes


def test_a_claim_whose_holder_is_gone_is_taken_over(tmp_path):
    path = tmp_path / "RUN.h5"
    child = FORK.Process(target=lambda: (claim.acquire(path), os._exit(0)))   # killed holding it: never released
    child.start()
    child.join()
    assert lock_path(path).exists() and f"pid={child.pid}" in lock_path(path).read_text()
    assert holder_of(path) is None                        # stale: its holder is gone
    with claimed(path):
        assert f"pid={os.getpid()}" in lock_path(path).read_text() and claim.holds(path)
        with claimed(path):                               # nested in one process: the same claim
            pass
        assert claim.holds(path)
    assert not lock_path(path).exists()


def _write_whole(path, text, barrier, results):
    barrier.wait()
    try:
        with written_whole(path) as partial:
            with open(partial, "w") as f:
                for _ in range(200):
                    f.write(text)
                    f.flush()
        results.put("wrote")
    except ClaimError as err:
        results.put(str(err))
    _leave(results)


def test_two_processes_writing_one_output_through_written_whole(tmp_path):
    """Outputs written whole (profiles, figures, reports) share NAME.partial: the second writer is refused while
    the first holds it, and the file is one writer's whole text, never a mixture."""
    path = tmp_path / "profile.csv"
    for trial in range(30):
        barrier, results = FORK.Barrier(2), FORK.Queue()
        texts = ["a" * 1000 + "\n", "b" * 1000 + "\n"]
        procs = [FORK.Process(target=_write_whole, args=(path, t, barrier, results)) for t in texts]
        for p in procs:
            p.start()
        got = [results.get(timeout=30) for _ in procs]
        for p in procs:
            p.join()
        assert "wrote" in got
        content = path.read_text()
        assert content in (texts[0] * 200, texts[1] * 200), trial
        for message in got:
            assert message == "wrote" or "is being written by PID" in message
        assert not list(tmp_path.glob("*.partial")) and not list(tmp_path.glob("*.lock"))


def four_beads(tmp_path, duration=0.05):
    """Four beads dropped onto a floor (scenes/bounce.toml's switches): ~60,000 steps, 51 frames, a second or two."""
    text = (ROOT / "scenes/bounce.toml").read_text()
    text = text[:text.index("[[particles]]")].replace("output_interval = 1.0e-5", "output_interval = 1.0e-3")
    text = text.replace("duration = 2.0e-3", f"duration = {duration!r}")
    for k in range(4):
        text += f"[[particles]]\nposition = [{0.004 * k!r}, 0.003, 0.0]\nradius = 0.0015\n"
    path = tmp_path / "four.toml"
    path.write_text(text)
    return path


def _granval_run(scene, out, engine, delay):
    time.sleep(delay)
    return subprocess.Popen([sys.executable, "-m", "granval.cli", "run", str(scene), "--out", str(out), "--quiet",
                             "--engine", engine], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("engine, delays", [
    ("numba", (0.0, 0.2)),                                                         # the fast tier's two
    pytest.param("numba", (0.0, 0.0, 0.05, 0.1, 0.2, 0.4), marks=pytest.mark.slow),
    pytest.param("liggghts", (0.0, 0.2), marks=pytest.mark.slow)])
def test_two_runs_of_one_output_started_together(tmp_path, engine, delays):
    """`granval run` twice on one --out, the second 0 to 0.4 s after the first (each holds the claim from before the
    scene is read until its file is renamed into place, over a second): every time one run writes a whole,
    readable trajectory and the other is refused in one line naming the holder, and no scratch file is left."""
    scene = four_beads(tmp_path)
    out = tmp_path / "R.h5"
    for delay in delays:
        for leftover in tmp_path.glob("R.*"):
            leftover.unlink()
        first = _granval_run(scene, out, engine, 0.0)
        second = _granval_run(scene, out, engine, delay)
        done = [(p.wait(timeout=300), *p.communicate()) for p in (first, second)]
        codes = sorted(code for code, _, _ in done)
        assert codes == [0, 2], (delay, done)
        ok = next(d for d in done if d[0] == 0)
        refused = next(d for d in done if d[0] == 2)
        lines = refused[2].strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"granval: error: {out} is being written by PID "), done
        assert "Traceback" not in refused[2] and refused[1] == ""
        assert ok[1].startswith(f"wrote {out}")
        traj = read_trajectory(out)                        # whole and readable
        assert traj.position.shape == (51, 4, 3) and traj.step[-1] == traj.attrs["steps"]
        left = sorted(p.name for p in tmp_path.iterdir() if p.name not in ("R.h5", "R.xdmf", "four.toml"))
        assert left == [], left


def test_a_forked_child_does_not_inherit_its_parents_claim(tmp_path):
    """A child forked while its parent holds a claim is refused like any other process, and its giving back what
    it never held leaves the parent's claim (and its lock file) in place."""
    path = tmp_path / "RUN.h5"
    results = FORK.Queue()

    def child():
        claim.release(path)                          # not its claim: nothing happens to the parent's
        try:
            claim.acquire(path)
            results.put("held")
        except ClaimError as err:
            results.put(str(err))
        _leave(results)
    with claimed(path):
        p = FORK.Process(target=child)
        p.start()
        got = results.get(timeout=30)
        p.join()
        assert f"is being written by PID {os.getpid()} " in got, got
        assert lock_path(path).exists() and claim.holds(path)
        assert f"pid={os.getpid()}" in lock_path(path).read_text()
    assert not lock_path(path).exists()
