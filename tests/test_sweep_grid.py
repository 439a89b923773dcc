"""Grids of train() runs (rrcc sweep) on the local backend: layout, resume, storage URIs and
bad input."""

import csv

import pytest

from rrcc_torch.trainers.cli import main
from rrcc_torch.trainers.grid import run_grid
from rrcc_torch.trainers.online import read_curve
from rrcc_torch.trainers.sweep import Storage, SweepError

RUN = {"task": "target-2", "steps": 200, "window": 100, "log": lambda line: None}


def _files(folder):
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def test_cli_sweep_writes_each_run_and_a_summary_and_the_same_command_resumes(tmp_path, capsys):
    results = tmp_path / "grid"
    command = ["sweep", "--task", "target-2", "--steps", "200", "--window", "100", "--seeds",
               "2", "--workers", "1", "--grid", "alpha_p=0.001,0.01", "--grid",
               "algo=ngac,qlearning", "--results", str(results)]
    main(command)
    labels = [f"alpha_p={a},algo={b}" for a in ("0.001", "0.01") for b in ("ngac", "qlearning")]
    assert sorted(p.name for p in (results / "runs").iterdir()) == sorted(
        f"{label}_seed{seed}.csv" for label in labels for seed in range(2))
    rows = list(csv.DictReader((results / "summary.csv").open()))
    assert [(r["label"], r["seed"]) for r in rows] == [(label, str(seed)) for label in labels
                                                       for seed in range(2)]
    curve = read_curve(results / "runs" / "alpha_p=0.01,algo=qlearning_seed1.csv")
    assert float(rows[-1]["end_of_training"]) == pytest.approx(
        sum(r["avg_reward"] for r in curve) / len(curve))
    work = results / "work" / "alpha_p=0.01,algo=qlearning_seed1"
    assert (work / "checkpoint.pt").is_file()
    assert (work / "curve.csv").read_bytes() == (
        results / "runs" / "alpha_p=0.01,algo=qlearning_seed1.csv").read_bytes()  # as written
    out = capsys.readouterr().out
    assert out.count("finished ") == 8 and f"wrote {results / 'summary.csv'}" in out
    before = _files(results)
    main(command)  # all done: nothing retrained
    assert "8 of 8 runs done" in capsys.readouterr().out
    assert _files(results) == before


def test_a_grid_on_a_storage_uri_keeps_checkpoints_there_and_resumes_a_cut_run(tmp_path):
    from rrcc_torch.trainers import train

    store = tmp_path / "store"
    uri = f"file://{store}"
    run_grid({"alpha_p": [0.001]}, seeds=1, results=tmp_path / "a", storage=uri, workers=1,
             **{**RUN, "steps": 300})
    assert (store / "alpha_p=0.001_seed0" / "checkpoint.pt").is_file()
    assert not (tmp_path / "a" / "work").exists()
    # a run cut after its first checkpoint, in a second storage, continues where it stopped
    cut = tmp_path / "cut"
    train(task="target-2", steps=300, window=100, alpha_p=0.001, seed=0, checkpoint_every=100,
          out=cut / "alpha_p=0.001_seed0", stop_after=100)
    lines = []
    run_grid({"alpha_p": [0.001]}, seeds=1, results=tmp_path / "b", storage=f"file://{cut}",
             workers=1, **{**RUN, "steps": 300, "checkpoint_every": 100, "log": lines.append})
    assert any("resumed from step 100" in line for line in lines)

    def no_seconds(path):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in read_curve(path)]

    assert no_seconds(tmp_path / "b" / "runs" / "alpha_p=0.001_seed0.csv") == no_seconds(
        tmp_path / "a" / "runs" / "alpha_p=0.001_seed0.csv")


def test_a_grid_over_longer_finished_runs_is_refused_and_changes_nothing(tmp_path):
    run_grid({"alpha_p": [0.001]}, seeds=1, results=tmp_path, workers=1, **RUN)
    before = _files(tmp_path)
    with pytest.raises(SweepError, match="holds a run of 200 steps"):
        run_grid({"alpha_p": [0.001]}, seeds=1, results=tmp_path, workers=1,
                 **{**RUN, "steps": 100})
    with pytest.raises(SweepError, match=r"checkpoint of another run \(window 100\)"):
        (tmp_path / "runs" / "alpha_p=0.001_seed0.csv").rename(tmp_path / "kept.csv")
        run_grid({"alpha_p": [0.001]}, seeds=1, results=tmp_path, workers=1,
                 **{**RUN, "window": 50})
    (tmp_path / "kept.csv").rename(tmp_path / "runs" / "alpha_p=0.001_seed0.csv")
    assert _files(tmp_path) == before


@pytest.mark.parametrize("grid, settings, message", [
    ({"seed": [0, 1]}, {}, "the seeds are seeds="),
    ({"alpha": [0.1]}, {"alpha": 0.2}, "given both as a fixed setting and in the grid"),
    ({"alpha_p": []}, {}, "must be a non-empty list"),
    ({"alpha_p": [-1.0]}, {}, "alpha_p"),
    ({"speed": [1]}, {}, "'speed' is not a setting"),
    ({"alpha_p": [0.001, 0.001]}, {}, r"names some runs twice \(alpha_p=0.001\)"),
    ({"alpha_p": [0.001]}, {"steps": 250}, "steps must be a multiple of window in a grid"),
])
def test_bad_grids_are_refused_before_anything_is_written(tmp_path, grid, settings, message):
    with pytest.raises(ValueError, match=message):
        run_grid(grid, seeds=1, results=tmp_path / "grid", workers=1, **{**RUN, **settings})
    assert not (tmp_path / "grid").exists()


@pytest.mark.parametrize("argv, message", [
    (["--grid", "seed=0,1"], "the seeds are --seeds"),
    (["--grid", "alpha_p=0.1,x"], "invalid float value: 'x'"),
    (["--grid", "algo=ngac,ppo"], "algo takes one of"),
    (["--grid", "alpha_p"], "must be SETTING=V1,V2"),
    (["--alpha-p", "0.1", "--grid", "alpha_p=0.2"], "--alpha-p given both"),
    (["--grid", "gamma=0.9", "--grid", "gamma=0.8"], "each setting goes in one --grid"),
    (["--address", "auto"], "needs the ray backend"),
    (["--storage", "nope://bucket"], "not a URI that pyarrow.fs can open"),
])
def test_cli_sweep_refuses_bad_input_naming_it(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", "--task", "target-2", "--steps", "100", "--window", "100", "--results",
              str(tmp_path / "grid"), *argv])
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "grid").exists()


def test_a_storage_path_and_a_file_uri_read_the_same_checkpoint(tmp_path):
    run_grid(None, seeds=1, results=tmp_path, workers=1, **RUN)
    key = "run_seed0"
    here, there = Storage(tmp_path / "work"), Storage(f"file://{tmp_path / 'work'}")
    assert here.read_bytes(key, "curve.csv") == there.read_bytes(key, "curve.csv")
    assert here.checkpoint(key)["step"] == there.checkpoint(key)["step"] == 200
    assert there.checkpoint("no-such-run") is None


def test_a_later_attempt_on_a_storage_uri_takes_the_run_over_and_the_earlier_one_writes_nothing(
        tmp_path):
    storage = Storage(f"file://{tmp_path / 'store'}")
    with storage.folder("run_seed0") as (early, early_upload):
        (early / "curve.csv").write_bytes(b"step\r\n")
        early_upload()
        with storage.folder("run_seed0") as (late, late_upload):
            assert (late / "curve.csv").read_bytes() == b"step\r\n"
            (late / "curve.csv").write_bytes(b"step\r\n1000\r\n")
            late_upload()
            (early / "curve.csv").write_bytes(b"stale")
            with pytest.raises(RuntimeError, match="taken over by another attempt"):
                early_upload()
    assert storage.read_bytes("run_seed0", "curve.csv") == b"step\r\n1000\r\n"


@pytest.mark.parametrize("change, named", [
    (["--gamma", "0.95"], "gamma 0.9"), (["--algo", "qlearning"], "algo 'ngac'"),
    (["--cells", "7"], "cells None"), (["--task", "crawler-1"], "task 'target-2'")])
def test_a_finished_grid_rerun_with_other_settings_is_refused_not_counted_done(change, named,
                                                                              tmp_path, capsys):
    results = tmp_path / "grid"
    command = ["sweep", "--task", "target-2", "--steps", "100", "--window", "50", "--seeds",
               "1", "--workers", "1", "--grid", "alpha_p=0.001,0.01", "--results", str(results)]
    main(command)
    before = _files(results)
    main([*command, "--cells", "20", "--sweeps", "10"])  # the values the runs used: done
    assert "2 of 2 runs done" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([*command, *change])
    err = capsys.readouterr().err
    assert "is a checkpoint of another run" in err and named in err
    assert _files(results) == before
