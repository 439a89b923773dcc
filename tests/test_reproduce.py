"""Sweeps resume and skip finished runs; aggregation and the results page's claim logic."""

import csv
import json
import subprocess
from pathlib import Path

import pytest

from rrcc_torch.trainers.paper.report import write_report
from rrcc_torch.trainers.paper.reproduce import aggregate, run_sweep


def _lengths(windows: int) -> dict[str, int]:
    """Run lengths for write_report: every figure's runs have ``windows`` windows here."""
    from rrcc_torch.trainers.paper.reproduce import FIGURES

    return {figure: 1000 * windows for figure in FIGURES}


def _write_run(folder, label, seed, values):
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / f"{label}_seed{seed}.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["step", "avg_reward", "td_error", "seconds"])
        writer.writeheader()
        for i, v in enumerate(values):
            writer.writerow({"step": 1000 * (i + 1), "avg_reward": v, "td_error": 0.0,
                             "seconds": 10.0 * (i + 1)})


def test_sweep_writes_finished_runs_and_a_rerun_skips_them(tmp_path):
    where = {"results": tmp_path / "results", "work": tmp_path / "work"}
    lines: list[str] = []
    run_sweep("fig13", seeds=1, steps=1000, workers=1, labels=["ngac-0.001", "qlearning"],
              log=lines.append, **where)
    runs = sorted(p.name for p in (tmp_path / "results" / "fig13" / "runs").iterdir())
    assert runs == ["ngac-0.001_seed0.csv", "qlearning_seed0.csv"]
    assert (tmp_path / "results" / "fig13.png").is_file()
    lines.clear()
    run_sweep("fig13", seeds=1, steps=1000, workers=1, labels=["ngac-0.001", "qlearning"],
              log=lines.append, **where)
    assert lines == [f"fig13: 2 of 2 runs done (curves of the requested length in "
                     f"{where['results']}), 0 to run with 1 worker(s)"]


@pytest.mark.parametrize(
    "steps, error, message",
    [
        (1500, ValueError, "steps must be a multiple of the curve's window of 1000 decision steps"),
        (999, ValueError, "got 999"),
        (0, ValueError, "steps must be an int >= 1, got 0"),
        (2000.0, ValueError, "steps must be an int >= 1, got 2000.0"),
    ],
)
def test_sweep_refuses_steps_that_are_not_whole_windows_before_running(steps, error, message,
                                                                       tmp_path):
    with pytest.raises(error) as info:
        run_sweep("fig13", seeds=1, steps=steps, workers=1, results=tmp_path / "results",
                  work=tmp_path / "work", log=lambda line: None)
    assert message in str(info.value)
    assert not any(tmp_path.iterdir())


def test_aggregate_gives_mean_and_std_over_runs_and_the_tail_average(tmp_path):
    runs = tmp_path / "fig7" / "runs"
    _write_run(runs, "qlearning", 0, [0.0] * 5 + [1.0] * 5)
    _write_run(runs, "qlearning", 1, [0.0] * 5 + [3.0] * 5)
    aggregate("fig7", tmp_path)
    summary = json.loads((tmp_path / "fig7.json").read_text())["labels"]["qlearning"]
    assert summary["runs"] == 2 and summary["final_mean"] == 2.0 and summary["final_std"] == 1.0
    rows = list(csv.DictReader((tmp_path / "fig7.csv").open()))
    assert rows[-1]["mean"] == "2.0" and rows[-1]["std"] == "1.0"


def test_claims_are_answered_from_the_numbers(tmp_path):
    for figure, ngac, q in [("fig7", 1.0, 2.0), ("fig8", 1.5, 2.0), ("fig9", 3.0, 2.0),
                            ("fig10", 4.0, 2.0), ("fig14", 0.1, 0.2)]:
        runs = tmp_path / figure / "runs"
        for seed, jitter in enumerate([-0.5, 0.5]):
            _write_run(runs, "ngac-0.001", seed, [ngac + jitter] * 5)
            _write_run(runs, "qlearning", seed, [q + jitter / 10] * 5)
    out = write_report(tmp_path, tmp_path / "results.md", lengths=_lengths(5))
    text = out.read_text()
    assert "| Q-learning wins with 1 leg (Fig. 7) | **yes** |" in text
    assert "| NGAC wins with 4 legs (Fig. 10) | **yes** |" in text
    assert "| NGAC wins with 8 links (Fig. 14) | **no** |" in text
    assert "gap larger than the std" in text
    assert "| NGAC improves with dimension while Q-learning does not (Fig. 7-10) | **yes** |" \
        in text
    assert "| NGAC's spread is larger | **yes (tentative)** |" in text  # 2 runs, 5 figures
    assert "Not run yet." in text  # fig13 has no runs


def test_win_claims_count_the_pairs_of_runs_where_ngac_ended_above_q_learning(tmp_path):
    for figure, ngac, q in [("fig10", [4.0, 4.5, 2.0], [2.0, 3.0]),
                            ("fig14", [-0.4, 0.6], [0.15, 0.25])]:
        runs = tmp_path / figure / "runs"
        for seed, value in enumerate(ngac):
            _write_run(runs, "ngac-0.001", seed, [value] * 5)
        for seed, value in enumerate(q):
            _write_run(runs, "qlearning", seed, [value] * 5)
    text = write_report(tmp_path, tmp_path / "results.md", lengths=_lengths(5)).read_text()
    # fig10: 4.0 and 4.5 beat both, 2.0 ties one (a half) and loses one
    assert "a run of NGAC above one of Q-learning in 4.5 of 6 pairs" in text
    # fig14: the NGAC mean (0.1) is below Q-learning's (0.2), yet one run beats both
    assert "| NGAC wins with 8 links (Fig. 14) | **no** |" in text
    assert "a run of NGAC above one of Q-learning in 2 of 4 pairs" in text


def test_spread_claim_is_settled_only_with_five_runs_in_every_figure(tmp_path):
    for figure in ("fig7", "fig8", "fig9", "fig10", "fig13", "fig14"):
        runs = tmp_path / figure / "runs"
        for seed, jitter in enumerate([-0.5, 0.5, -0.2, 0.2, 0.0]):
            _write_run(runs, "ngac-0.001", seed, [3.0 + jitter] * 5)
            _write_run(runs, "qlearning", seed, [2.0 + jitter / 10] * 5)
    text = write_report(tmp_path, tmp_path / "results.md", lengths=_lengths(5)).read_text()
    assert "| NGAC's spread is larger | **yes** |" in text


def test_a_win_needs_a_learner_that_beats_random_and_still_rising_curves_are_named(tmp_path):
    flat, rising = [0.001] * 40, [0.0] * 20 + [1.0] * 20
    runs = tmp_path / "fig9" / "runs"
    for seed in range(2):
        _write_run(runs, "ngac-0.001", seed, flat)  # far below the pretrained margin
        _write_run(runs, "qlearning", seed, flat)
    runs = tmp_path / "fig8" / "runs"
    for seed in range(2):
        _write_run(runs, "ngac-0.001", seed, rising)
        _write_run(runs, "qlearning", seed, flat)
    text = write_report(tmp_path, tmp_path / "results.md", lengths=_lengths(40)).read_text()
    assert "| NGAC wins with 3 legs (Fig. 9) | **no** | neither learner learned" in text
    assert "8 of 240 runs finished" in text
    assert "still moving when training stopped: fig8 ngac-0.001 (+1.000)." in text
    assert "| ngac-0.001 | 2 | 40000 | 1.000 ± 0.000 | 0.500 | 0.000 (1000) | +1.000 |" in text


def test_a_finished_sweep_states_its_wall_time_instead_of_a_projection(tmp_path):
    from rrcc_torch.trainers.paper.reproduce import FIGURES, LABELS

    for figure in FIGURES:
        for label in LABELS:
            for seed in range(10):  # 5 windows of 10 s each: 240 runs, 12,000 s of one worker
                _write_run(tmp_path / figure / "runs", label, seed, [0.5] * 5)
    text = write_report(tmp_path, tmp_path / "results.md", lengths=_lengths(5)).read_text()
    assert "240 of 240 runs finished" in text
    assert "sum to 3.3 h of one worker" in text
    assert "about 1.7 h of wall time for the whole sweep (1M decision steps)." in text
    assert "at the same time per step" not in text


def test_committed_results_page_matches_the_committed_results(tmp_path):
    """docs/results.md is regenerated whenever results/ changes (`python -m
    rrcc_torch.trainers.paper.report --readme README.md`): in a clean checkout its tables and status
    equal a fresh report of the committed results."""
    root = Path(__file__).resolve().parent.parent
    try:
        dirty = subprocess.run(["git", "status", "--porcelain", "results", "docs/results.md"],
                               cwd=root, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: cannot tell committed results from a running sweep's")
    if dirty.strip():
        pytest.skip("results/ or docs/results.md has uncommitted changes (a sweep is running?)")
    fresh = write_report(root / "results", tmp_path / "results.md", refresh=False).read_text()
    committed = (root / "docs" / "results.md").read_text()

    def numbers(text):
        return [ln for ln in text.splitlines() if ln.startswith("|") or " runs finished" in ln]

    assert numbers(fresh) == numbers(committed)


def test_longer_runs_are_collected_under_their_own_names_and_listed_on_the_page(tmp_path):
    from rrcc_torch.trainers import train
    from rrcc_torch.trainers.paper.longer import collect

    results = tmp_path / "results"
    train(task="target-2", algo="ngac", steps=300, window=100, seed=3, alpha_p=0.0005,
          out=tmp_path / "runs" / "anything")
    (tmp_path / "runs" / "unfinished").mkdir()  # no checkpoint: skipped
    written = collect(tmp_path / "runs", results)
    assert [p.name for p in written] == ["target-2-ngac-0.0005_seed3.csv"]
    assert written[0].read_text() == (tmp_path / "runs" / "anything" / "curve.csv").read_text()
    assert (results / "long.png").is_file()
    page = write_report(results, tmp_path / "results.md", refresh=False).read_text()
    section = page.split("## Longer runs", 1)[1].split("##", 1)[0]
    rows = [r["avg_reward"] for r in csv.DictReader(written[0].open())]
    assert f"| target-2-ngac-0.0005_seed3 | {sum(map(float, rows)) / 3:.3f} (300) |" in section


def test_longer_given_one_run_or_a_folder_without_runs_names_it_and_writes_nothing(tmp_path):
    from rrcc_torch.trainers import train
    from rrcc_torch.trainers.paper.longer import collect

    run = tmp_path / "runs" / "one"
    train(task="target-2", steps=100, window=50, seed=0, out=run)
    with pytest.raises(FileNotFoundError, match=r"is one run's folder: pass the folder that "
                                                r"holds the run folders \(here .*runs\)"):
        collect(run, tmp_path / "results")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no run folders"):
        collect(tmp_path / "empty", tmp_path / "results")
    assert not (tmp_path / "results").exists()


@pytest.mark.parametrize("argv, said, unwritten", [
    (["longer", "--runs", "no-runs", "--results", "results"], "no folder {} of longer runs",
     "results"),
    (["report", "--results", "typo", "--out", "page.md"], "no results folder {}", "page.md")])
def test_a_paper_step_reading_a_missing_folder_names_it_and_writes_nothing(argv, said,
                                                                           unwritten, tmp_path,
                                                                           capsys):
    from rrcc_torch.trainers.cli import main

    paths = [a if a.startswith("-") or a in ("longer", "report") else str(tmp_path / a)
             for a in argv]
    with pytest.raises(SystemExit) as exit_info:
        main(["paper", *paths])
    assert exit_info.value.code == 2
    assert said.format(paths[2]) in capsys.readouterr().err
    assert not (tmp_path / unwritten).exists()


def test_a_figure_counts_only_runs_of_its_length_and_names_the_shorter_ones(tmp_path):
    runs = tmp_path / "fig9" / "runs"
    _write_run(runs, "qlearning", 0, [1.0] * 10)
    _write_run(runs, "qlearning", 1, [5.0] * 5)  # a run still being extended
    lengths = {**_lengths(5), "fig9": 10_000}
    text = write_report(tmp_path, tmp_path / "results.md", lengths=lengths).read_text()
    summary = json.loads((tmp_path / "fig9.json").read_text())["labels"]["qlearning"]
    assert summary["runs"] == 1 and summary["final_mean"] == 1.0
    assert "Run length: 5,000 (10,000 for fig9) decision steps per run" in text
    assert "fig9: 1 run(s) at fewer steps" in text
    _write_run(runs, "qlearning", 0, [1.0] * 5)  # now no run has the figure's length
    kept = {p.name: p.read_bytes() for p in tmp_path.glob("fig9.*")}
    lines: list[str] = []
    text = write_report(tmp_path, tmp_path / "results.md", lengths=lengths,
                        log=lines.append).read_text()
    assert {p.name: p.read_bytes() for p in tmp_path.glob("fig9.*")} == kept  # png too
    assert lines == [f"fig9: kept {tmp_path / 'fig9'}.csv, .json and .png as they were: no "
                     f"finished run of 10,000 steps in {runs}"]
    claims = {row.split(" | ")[0].lstrip("| "): row for row in text.splitlines()
              if row.startswith("| ") and " | **" in row}
    assert "fig9: 2 run(s) at fewer steps" in claims["NGAC wins with 3 legs (Fig. 9)"]
    assert "fig9" not in claims["Q-learning wins with 1 leg (Fig. 7)"]  # only its own figure
    assert "fig9: 2 run(s)" not in claims["NGAC wins with 8 links (Fig. 14)"]


def test_a_win_judged_on_a_single_run_says_whose_run_is_single(tmp_path):
    runs = tmp_path / "fig10" / "runs"
    _write_run(runs, "ngac-0.001", 0, [2.0] * 5)
    _write_run(runs, "ngac-0.001", 1, [1.0] * 5)
    _write_run(runs, "qlearning", 0, [0.0] * 5)
    text = write_report(tmp_path, tmp_path / "results.md", lengths=_lengths(5)).read_text()
    row = next(r for r in text.splitlines() if r.startswith("| NGAC wins with 4 legs"))
    assert "**yes (tentative)**" in row
    assert "one run of Q-learning, no spread yet" in row


def test_a_sweep_of_shorter_runs_into_results_with_longer_ones_is_refused_and_changes_nothing(
        tmp_path):
    from rrcc_torch.trainers.paper.reproduce import LABELS, SweepError

    results = tmp_path / "results"
    for label in LABELS:  # finished runs of 3,000 steps, as a committed figure has them
        _write_run(results / "fig13" / "runs", label, 0, [0.1, 0.2, 0.3])
    aggregate("fig13", results, steps=3000)
    before = {p: p.read_bytes() for p in results.rglob("*") if p.is_file()}
    with pytest.raises(SweepError, match="holds a run of 3,000 steps") as info:
        run_sweep("fig13", seeds=1, steps=1000, workers=1, results=results,
                  log=lambda line: None)
    assert "4 of 4 runs would overwrite finished work" in str(info.value)
    assert {p: p.read_bytes() for p in results.rglob("*") if p.is_file()} == before


def test_cli_reproduce_works_in_a_scratch_folder_with_one_bar_and_a_line_per_run(
        tmp_path, monkeypatch, capsys):
    from rrcc_torch.trainers.cli import main

    monkeypatch.chdir(tmp_path)  # a checkout: results/ would be the committed one
    main(["reproduce", "fig13", "--seeds", "1", "--steps", "1000", "--workers", "1"])
    scratch = tmp_path / "runs" / "reproduce"
    assert sorted(p.name for p in (scratch / "fig13" / "runs").iterdir()) == sorted(
        f"{label}_seed0.csv" for label in ("ngac-0.001", "qlearning", "ngac-0.0005",
                                           "ngac-0.00025"))
    assert (scratch / "work" / "fig13" / "qlearning_seed0" / "checkpoint.pt").is_file()
    assert not (tmp_path / "results").exists()
    captured = capsys.readouterr()
    finished = [line for line in captured.out.splitlines() if line.startswith("finished ")]
    assert len(finished) == 4
    assert finished[0].startswith("finished fig13 ngac-0.001 seed 0: 1,000 steps, end of "
                                  "training ")
    bar = captured.err.replace("\r", "\n")
    assert "0/4 runs" in bar and "4/4 runs: 100%" in bar and "4.00k/4.00k" in bar


def test_a_summary_of_shorter_runs_than_its_figures_length_answers_no_claim(tmp_path):
    # as `rrcc reproduce fig9 --steps 5000` leaves it: its runs and summary, 5 windows each
    runs = tmp_path / "fig9" / "runs"
    for seed in range(2):
        _write_run(runs, "ngac-0.001", seed, [1.0] * 5)
        _write_run(runs, "qlearning", seed, [0.0] * 5)
    aggregate("fig9", tmp_path, steps=5000, log=lambda line: None)
    short = write_report(tmp_path, tmp_path / "short.md", lengths=_lengths(40)).read_text()
    assert "| NGAC wins with 3 legs (Fig. 9) | **in progress** | waits for runs of the full " \
           "length (fig9: 4 run(s) at fewer steps" in short
    assert "0 of 240 runs finished" in short and "nan" not in short
    assert "fig2.png" not in short  # never drawn here
    whole = write_report(tmp_path, tmp_path / "whole.md", lengths=_lengths(5)).read_text()
    assert "| NGAC wins with 3 legs (Fig. 9) | **yes" in whole and "4 of 240" in whole
