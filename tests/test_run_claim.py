"""One run per folder: the folder is claimed before anything is written, even when two runs
start at the same instant; the second is refused in one line; a dead holder's claim is taken."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from rzjax import claim, run_folder, train_cli
from rzjax.errors import UserError

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
META = {"task": "point_mass", "reward": "dense", "seed": 0, "ppo": {"num_timesteps": 1000},
        "reward_zero": None, "task_overrides": {}, "clip": "ViT-B-32", "goal": ["g"]}

RACER = textwrap.dedent("""
    import json, os, sys, time
    from rzjax import atomic, run_folder
    from rzjax.errors import UserError
    out, go, tag = sys.argv[1:4]
    print("ready", flush=True)
    while not os.path.exists(go):  # both start prepare() at the same instant
        pass
    try:
        start = run_folder.prepare(out, json.loads(sys.argv[4]), resume=False, overwrite=False,
                                   log=lambda m: None)
    except UserError as e:
        print(f"refused: {e}", flush=True)
        sys.exit(1)
    atomic.write_json(os.path.join(out, "metadata.json"), {"tag": tag})
    time.sleep(1.0)  # a run that is a little slow: the other one must still be kept out
    print("won", flush=True)
""")


def _python(code: str, *args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code, *args], cwd=REPO, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def test_two_runs_started_at_once_one_is_refused(tmp_path):
    for rnd in range(3):
        out, go = tmp_path / f"run{rnd}", tmp_path / f"go{rnd}"
        procs = [_python(RACER, str(out), str(go), tag, json.dumps(META)) for tag in "ab"]
        for p in procs:
            assert p.stdout.readline().strip() == "ready"
        go.write_text("")
        results = [(p.wait(timeout=60), p.stdout.read(), p.stderr.read()) for p in procs]
        codes = sorted(code for code, _, _ in results)
        assert codes == [0, 1], results
        (winner_out, loser_out) = [o for c, o, _ in sorted(results, key=lambda r: r[0])]
        winner = procs[[c for c, _, _ in results].index(0)]
        assert winner_out.strip() == "won"
        line = loser_out.strip()
        assert line.count("\n") == 0 and "is in use by another run" in line, line
        assert f"pid {winner.pid} on " in line, line
        tag = "ab"[procs.index(winner)]
        assert json.loads((out / "metadata.json").read_text()) == {"tag": tag}  # one run's


def test_cli_into_a_claimed_folder_is_one_line_and_writes_nothing(tmp_path, capsys):
    run = tmp_path / "point_mass_dense_seed0"
    holder = _python("import sys, time\nfrom rzjax import claim\nclaim.claim(sys.argv[1])\n"
                     "print('held', flush=True)\ntime.sleep(120)", str(run))
    try:
        assert holder.stdout.readline().strip() == "held"
        code = train_cli.main(["--task", "point_mass", "--reward", "dense", "--num-envs", "8",
                               "--num-minibatches", "4", "--out", str(tmp_path), "--no-progress"])
    finally:
        holder.kill()
        holder.wait()
    err = capsys.readouterr().err
    assert code == 1 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert f"is in use by another run (pid {holder.pid} on " in err
    assert sorted(os.listdir(run)) == [claim.CLAIM_FILE]  # nothing of the refused run


def test_a_dead_holders_claim_is_taken_and_named(tmp_path):
    out = tmp_path / "run"
    dead = _python("import os, signal, sys\nfrom rzjax import claim\nclaim.claim(sys.argv[1])\n"
                   "os.kill(os.getpid(), signal.SIGKILL)", str(out))
    assert dead.wait(timeout=60) == -signal.SIGKILL
    notes = []
    start = run_folder.prepare(str(out), META, resume=False, overwrite=False, log=notes.append)
    try:
        assert start.claim.active and start.claim.stale.startswith(f"pid {dead.pid} on ")
        assert any("ended without releasing it" in n and str(dead.pid) in n for n in notes)
    finally:
        start.claim.release()
    # a released claim leaves no stale holder behind
    again = claim.claim(str(out))
    assert again.stale is None
    again.release()


def test_release_lets_the_next_run_in_and_a_claim_is_the_process_own(tmp_path):
    out = tmp_path / "run"
    first = claim.claim(str(out))
    assert claim.claim(str(out)) is first and claim.held(str(out)) is first  # same process
    probe = "import sys\nfrom rzjax import claim\nclaim.claim(sys.argv[1])"
    refused = _python(probe, str(out))
    assert refused.wait(timeout=60) == 1 and "is in use by another run" in refused.stderr.read()
    first.release()
    assert not first.active and claim.held(str(out)) is None
    taken = _python(probe, str(out))
    assert taken.wait(timeout=60) == 0, taken.stderr.read()


def test_overwrite_clears_the_folder_but_keeps_the_claim(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "metadata.json").write_text(json.dumps(META))
    (out / "checkpoints").mkdir()
    start = run_folder.prepare(str(out), META, resume=False, overwrite=True, log=lambda m: None)
    try:
        assert sorted(os.listdir(out)) == [claim.CLAIM_FILE]
        refused = _python("import sys\nfrom rzjax import claim\nclaim.claim(sys.argv[1])",
                          str(out))
        assert refused.wait(timeout=60) == 1
    finally:
        start.claim.release()


def test_a_refused_prepare_releases_its_claim(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "metadata.json").write_text(json.dumps(META))
    with pytest.raises(UserError, match="already holds a run"):
        run_folder.prepare(str(out), META, resume=False, overwrite=False)
    assert claim.held(str(out)) is None
