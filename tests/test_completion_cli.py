"""Bad flags of bench/completion_sense.py: one line on stderr naming the problem and the fix,
a non-zero exit code, a traceback only with --debug / RZJAX_DEBUG=1 (fast: nothing loads)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from completion_sense import (  # noqa: E402  (bench/ is not a package)
    UsageError,
    build_parser,
    compilation_cache_dir,
    main,
)


def error_lines(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err
    # mujoco.mjx's "Failed to import warp" notice is not ours (a separate fix removes it).
    return [line for line in err.splitlines() if line.strip() and "warp" not in line]


def run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's own errors
        code = e.code
    return code, error_lines(capsys)


@pytest.mark.parametrize(
    "argv, names",
    [
        (["--num-seeds", "1"], ["--num-seeds 1", "--num-seeds 2 or more"]),
        (["--num-seeds", "-3"], ["--num-seeds -3", "at least 2"]),
        (["--num-seeds", "many"], ["--num-seeds", "invalid int value", "--help"]),
        (["--bootstrap", "10"], ["--bootstrap 10", "--bootstrap 100 or more"]),
        (["--bootstrap", "x"], ["--bootstrap", "invalid int value"]),
        (["--alphas", "0.7,abc"], ["--alphas", "'abc' is not a number", "e.g. --alphas"]),
        (["--alphas", "0.7,1.5"], ["--alphas", "1.5 is outside [0, 1]"]),
        (["--alphas", "nan"], ["--alphas", "outside [0, 1]"]),
        (["--alphas", "0.7,0.7"], ["--alphas", "given twice"]),
        (["--alphas", ""], ["--alphas", "is not a number"]),
        (["--clip", "ViT-X-99"], ["--clip 'ViT-X-99'", "ViT-B-32", "tiny-random"]),
        (["--clip", "tiny"], ["--clip 'tiny'", "tiny-random"]),
        (["--tasks", "push_cube,nope"], ["--tasks", "nope", "push_cube"]),
        (["--first-seed", "4"], ["--first-seed 4", "--live-episodes"]),
        (["--vlmrm-alpha", "2"], ["--vlmrm-alpha 2", "[0, 1]"]),
        (["--k", "0"], ["--k 0", "> 0"]),
        (["--tau", "nan"], ["--tau nan", "finite"]),
    ],
)
def test_bad_flag_is_one_line(argv, names, capsys):
    code, lines = run(argv, capsys)
    assert code == 2  # argparse's and the command's own checks alike (rzjax.cli)
    assert len(lines) == 1, lines
    assert lines[0].startswith("completion_sense: error: ") and lines[0].endswith("(see --help)")
    for name in names:
        assert name in lines[0], (name, lines[0])


def test_out_on_a_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "report.md"
    f.write_text("not a folder")
    code, lines = run(["--out", str(f)], capsys)
    assert code == 2 and len(lines) == 1 and "is a file; pass a folder" in lines[0], lines


def test_debug_shows_the_traceback(capsys, monkeypatch):
    with pytest.raises(UsageError, match="--num-seeds 1"):
        main(["--num-seeds", "1", "--debug"])
    monkeypatch.setenv("RZJAX_DEBUG", "1")
    with pytest.raises(UsageError, match="--bootstrap 5"):
        main(["--bootstrap", "5"])
    monkeypatch.setenv("RZJAX_DEBUG", "0")
    assert main(["--bootstrap", "5"]) == 2


def test_missing_weights_is_one_line(tmp_path, capsys, monkeypatch):
    """No converted copy and no network: one line that names the convert command."""
    from rzjax.clip.config import model

    def offline(*a, **k):
        raise ConnectionError("no network")

    monkeypatch.setattr("rzjax.clip.conversion.download", offline)
    # no --no-compilation-cache: it would switch JAX's cache off for the rest of this process
    argv = ["--clip", "ViT-B-32", "--clip-cache-dir", str(tmp_path)]
    code, lines = run(argv, capsys)
    assert code == 2 and len(lines) == 1, lines  # a flag's fix, as python -m rzjax.train's
    assert "--clip ViT-B-32" in lines[0] and "python -m rzjax.clip.convert" in lines[0]
    assert "--clip tiny-random" in lines[0] and model("ViT-B-32").source in lines[0]


def test_compilation_cache_is_off_unless_asked():
    """As every rzjax command line (rzjax.caches): the flag, else JAX's own variable."""
    def where(argv, env):
        return compilation_cache_dir(build_parser().parse_args(argv), env)

    assert where([], {"RZJAX_CACHE_DIR": "/c"}) is None
    assert where([], {"JAX_COMPILATION_CACHE_DIR": "/j", "RZJAX_CACHE_DIR": "/c"}) == "/j"
    assert where(["--compilation-cache", "/d"], {"JAX_COMPILATION_CACHE_DIR": "/j"}) == "/d"
    assert where(["--no-compilation-cache"], {"JAX_COMPILATION_CACHE_DIR": "/j"}) is None
    assert where([], {}) is None


def test_the_live_episodes_hint_follows_the_error_type(monkeypatch, capsys):
    """Stored episodes that cannot serve (missing, stale) offer --live-episodes whatever their
    message says; an oracle that never succeeds does not."""
    import completion_sense

    from rzjax.completion.episodes import MissingEpisodesError, StaleEpisodesError
    from rzjax.completion.rollout import NoSuccessError

    for error, hint in ((StaleEpisodesError("made for another model"), True),
                        (MissingEpisodesError("no file at x"), True),
                        (NoSuccessError("push_cube: 0 of 4 succeeded; regenerate"), False)):
        def fail(a, error=error):
            raise error

        monkeypatch.setattr(completion_sense, "_run", fail)
        code, lines = run([], capsys)
        assert code == 1 and len(lines) == 1 and lines[0].startswith(f"error: {error}"), lines
        assert lines[0].endswith(" (or pass --live-episodes)") == hint, lines


def test_check_episodes_exits_1_only_when_the_states_changed(monkeypatch, tmp_path, capsys):
    import numpy as np

    from rzjax.completion import episodes, rollout

    def entry(seed):
        return dict(fingerprint="f", rejected=[], episodes=[
            dict(seed=seed, states={"qpos": np.full((4, 2), float(seed))})])

    stored = tmp_path / "paper_episodes.npz"
    episodes.write_store(stored, {"push_cube": entry(0)})
    calls, rolled = [], {}

    def regenerate(path, tasks, *, write, log):  # the rollout: minutes of MJX compile
        calls.append((path, tasks, write))
        return rolled

    monkeypatch.setattr(rollout, "regenerate", regenerate)
    argv = ["--check-episodes", "--tasks", "push_cube", "--episodes-file", str(stored)]
    for seed, code in ((0, 0), (1, 1)):
        rolled["push_cube"] = entry(seed)
        assert main(argv) == code
    assert calls == [(stored, ["push_cube"], False)] * 2  # --check writes nothing
    code, lines = run(["--check-episodes", "--tasks", "push_cube,nope"], capsys)
    assert code == 2 and len(lines) == 1 and "['nope'] are not paper tasks" in lines[0], lines
    code, lines = run(["--check-episodes", "--regenerate-episodes"], capsys)
    assert code == 2 and "not allowed with" in lines[0], lines
