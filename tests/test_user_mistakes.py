"""A scripted list of user mistakes: each gets a clear error, and no file that existed before
changes (every file of the run and results folders is hashed before and after)."""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from rrcc_torch.trainers import load_checkpoint, train
from rrcc_torch.trainers.cli import main as cli_main
from rrcc_torch.trainers.paper.reproduce import aggregate

STEPS, WINDOW, EVERY = 2000, 500, 1000  # the finished run every mistake starts from


def _hashes(*paths: Path) -> dict[str, str]:
    """``path -> sha256`` of every file in ``paths`` (files, or folders searched through)."""
    files = [p for path in paths for p in ([path] if path.is_file() else sorted(path.rglob("*")))]
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files if p.is_file()}


def _write_curve(path: Path, windows: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = [f"{1000 * (i + 1)},{0.1 * i},0.0,{i + 1.0}" for i in range(windows)]
    path.write_text("step,avg_reward,td_error,seconds\n" + "\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("finished") / "run"
    cli_main(["train", "--task", "target-2", "--steps", str(STEPS), "--window", str(WINDOW),
              "--checkpoint-every", str(EVERY), "--out", str(out), "--no-progress"])
    return out


@pytest.fixture
def run(finished_run, tmp_path) -> Path:
    """A copy of the finished run (checkpoint, curve, plot, CSV logs) for one test to abuse."""
    out = tmp_path / "run"
    shutil.copytree(finished_run, out)
    return out


@pytest.fixture(scope="module")
def committed_results(tmp_path_factory) -> Path:
    """A results folder like the committed one: fig13 with two runs of 2,000 steps each."""
    results = tmp_path_factory.mktemp("committed") / "results"
    for label in ("ngac-0.001", "qlearning"):
        _write_curve(results / "fig13" / "runs" / f"{label}_seed0.csv", 2)
    aggregate("fig13", results, steps=2000, log=lambda line: None)
    return results


@pytest.fixture
def results(committed_results, tmp_path) -> Path:
    copy = tmp_path / "results"
    shutil.copytree(committed_results, copy)
    return copy


def _refused(argv: list[str], capsys) -> str:
    """Run the CLI, expect exit code 2 and return what it printed on stderr."""
    with pytest.raises(SystemExit) as exit_info:
        cli_main(argv)
    assert exit_info.value.code == 2
    return capsys.readouterr().err


# (what the user typed with RUN/RESULTS/TMP standing for the folders, what the error must say)
MISTAKES = [
    pytest.param(["train", "--task", "target-2", "--out", "RUN"],
                 "already holds a run (checkpoint.pt, curve.csv, curve.png, logs); continue it "
                 "with resume=True (--resume)", id="train-into-a-finished-run"),
    pytest.param(["train", "--task", "target-2", "--out", "TMP/empty", "--resume"],
                 "no checkpoint.pt in TMP/empty to resume", id="resume-without-a-checkpoint"),
    pytest.param(["train", "--out", "RUN", "--resume", "--alpha-p", "0.5"],
                 "was trained with other settings (alpha_p 0.001 -> 0.5)",
                 id="resume-with-another-alpha-p"),
    pytest.param(["train", "--out", "RUN", "--resume", "--window", "250"],
                 "was trained with other settings (window 500 -> 250)",
                 id="resume-with-another-window"),
    pytest.param(["train", "--out", "RUN", "--resume", "--steps", "1000"],
                 "is already at step 2000, past steps=1000", id="resume-to-a-shorter-length"),
    pytest.param(["train", "--out", "RUN", "--resume", "--task", "crawler-1"],
                 "is a checkpoint for task 'target-2', not 'crawler-1'",
                 id="resume-with-another-task"),
    pytest.param(["train", "--task", "crawler-9"], "unknown task 'crawler-9'; choose one of",
                 id="unknown-task"),
    pytest.param(["train", "--env", "NoSuchEnv-v0", "--out", "TMP/new"],
                 "unknown task or gymnasium id 'NoSuchEnv-v0'", id="unknown-gymnasium-id"),
    pytest.param(["train", "--task", "target-2", "--out", "RUN/curve.csv"],
                 "RUN/curve.csv is a file, not a folder", id="out-is-a-file"),
    pytest.param(["train", "--out", "RUN", "--resume", "--force"],
                 "argument --force: not allowed with argument --resume",
                 id="resume-and-force-together"),
    pytest.param(["train", "--task", "target-2", "--out", "RUN", "--steps", "2.5"],
                 "argument --steps: invalid int value: '2.5'", id="steps-not-an-int"),
    pytest.param(["eval", "RUN/curve.csv"], "is not a readable rrcc checkpoint",
                 id="eval-a-curve-instead-of-a-checkpoint"),
    pytest.param(["eval", "crawler-9"], "'crawler-9' is neither a checkpoint file nor a "
                 "pretrained name", id="eval-an-unknown-name"),
    pytest.param(["render", "RUN/checkpoint.pt", "--gif", "TMP/gait.png"],
                 "must be a file name ending in .gif", id="render-to-a-png"),
    pytest.param(["render", "RUN/checkpoint.pt", "--gif", "TMP/gait.gif"],
                 "task 'target-2' has no renderer", id="render-a-task-without-a-renderer"),
    pytest.param(["reproduce", "fig13", "--results", "RESULTS", "--steps", "1000"],
                 "RESULTS/fig13/runs/ngac-0.001_seed0.csv holds a run of 2,000 steps",
                 id="sweep-shorter-runs-into-finished-results"),
    pytest.param(["reproduce", "fig13", "--steps", "1500", "--results", "RESULTS"],
                 "must be a multiple of 1000", id="sweep-steps-not-whole-windows"),
    pytest.param(["reproduce", "fig99"], "invalid choice: 'fig99'", id="unknown-figure"),
    pytest.param(["reproduce", "fig2", "--seeds", "3", "--results", "RESULTS"],
                 "fig2 takes none of them (got --seeds)", id="sweep-options-for-fig2"),
    pytest.param(["reproduce", "fig13", "--results", "RESULTS/fig13.csv"],
                 "fig13.csv is a file, not a folder", id="results-is-a-file"),
]


@pytest.mark.parametrize("argv, message", MISTAKES)
def test_a_user_mistake_gets_a_clear_error_and_changes_no_file(argv, message, run, results,
                                                               tmp_path, capsys, no_env):
    def fill(text: str) -> str:
        return (text.replace("RUN", str(run)).replace("RESULTS", str(results))
                .replace("TMP", str(tmp_path)))

    (tmp_path / "empty").mkdir()
    before = _hashes(tmp_path)
    err = _refused([fill(a) for a in argv], capsys)
    assert fill(message) in err
    assert _hashes(tmp_path) == before


def test_a_second_run_into_a_folder_in_use_is_refused_naming_the_process(tmp_path, capsys):
    out = tmp_path / "busy"
    script = ("from rrcc_torch.trainers import train; "
              f"train(task='target-2', steps=10**7, checkpoint_every=10**7, out={str(out)!r})")
    first = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 120
        while not ((out / ".lock").is_file() and (out / ".lock").read_text().strip()):
            assert first.poll() is None and time.monotonic() < deadline, "no run started"
            time.sleep(0.2)
        before = _hashes(out)
        for argv in (["train", "--task", "target-2", "--out", str(out)],
                     ["train", "--task", "target-2", "--out", str(out), "--force"]):
            err = _refused(argv, capsys)
            assert f"{out} is in use: pid {first.pid} is training into it" in err
        assert _hashes(out) == before
    finally:
        first.kill()
        first.wait()
    # the lock dies with its process: the folder can be trained into again
    train(task="target-2", steps=100, window=50, out=out, force=True)


def test_ctrl_c_during_a_checkpoint_write_keeps_the_previous_checkpoint(run, monkeypatch):
    before = _hashes(run)
    real_save = torch.save

    def interrupted(obj, path, *args, **kwargs):
        Path(path).write_bytes(b"half a checkpoint")  # the write had begun
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(task="target-2", steps=3000, window=WINDOW, checkpoint_every=EVERY, out=run,
              resume=True)
    after = _hashes(run)
    curve = str(run / "curve.csv")  # written just before the checkpoint: it gained its windows
    assert {k: v for k, v in after.items() if k != curve} == \
        {k: v for k, v in before.items() if k != curve}
    assert not list(run.glob("*.tmp"))
    monkeypatch.setattr(torch, "save", real_save)
    assert load_checkpoint(run / "checkpoint.pt")["step"] == STEPS
    resumed = train(task="target-2", steps=3000, window=WINDOW, checkpoint_every=EVERY,
                    out=run, resume=True)
    assert [r["step"] for r in resumed.curve] == [500.0 * (i + 1) for i in range(6)]


def test_a_full_disk_during_a_checkpoint_write_is_a_clear_error_and_keeps_the_checkpoint(
        run, monkeypatch, capsys):
    def no_space(obj, path, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    ckpt = str(run / "checkpoint.pt")
    before = _hashes(run)[ckpt]
    monkeypatch.setattr(torch, "save", no_space)
    err = _refused(["train", "--out", str(run), "--resume", "--steps", "3000", "--no-progress"],
                   capsys)
    assert (f"could not write {ckpt} (No space left on device); the previous checkpoint is "
            "kept") in err
    assert _hashes(run)[ckpt] == before
    assert not list(run.glob("*.tmp"))


def test_the_report_keeps_a_figure_whose_runs_are_of_another_length(results, tmp_path):
    from rrcc_torch.trainers.paper.report import write_report

    figure = [p for p in results.iterdir() if p.is_file()]
    before = _hashes(*figure)
    lines: list[str] = []
    write_report(results, tmp_path / "results.md", lengths={"fig13": 5000}, log=lines.append)
    assert _hashes(*figure) == before
    assert lines == [f"fig13: kept {results / 'fig13'}.csv, .json and .png as they were: no "
                     f"finished run of 5,000 steps in {results / 'fig13' / 'runs'}"]


def test_force_with_an_env_that_cannot_be_built_keeps_the_old_run(run):
    before = _hashes(run)
    with pytest.raises(ValueError, match="discrete actions are not supported"):
        train(env="CartPole-v1", steps=100, window=50, out=run, force=True)
    assert _hashes(run) == before
