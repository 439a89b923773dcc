"""Write docs/results.md (and each figure's aggregate in results/) from the committed runs.

The page puts our figures beside the paper's statements and answers each of the paper's claims
(those of its Sec. 5 that the page's table names) yes or no with the numbers.

Run ``rrcc paper report`` after a sweep; every number on the page
comes from ``results/`` (and ``results/bench_selection.json`` for the sampling-cost claim).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

from rrcc_torch.trainers.paper.figures import REACH_FIGURES
from rrcc_torch.trainers.paper.longer import read_long
from rrcc_torch.trainers.paper.pretrain import RANDOM_REWARD, beats_random
from rrcc_torch.trainers.paper.reproduce import (
    DEFAULT_STEPS,
    FIGURES,
    LABELS,
    aggregate,
    describe_lengths,
    last_step,
    tail_mean,
)

__all__ = ["write_report"]

PAPER = {
    "fig7": "Q-learning outperforms NGAC when the spaces are small (one leg).",
    "fig8": "NGAC improves as the state-action space grows (two legs).",
    "fig9": "NGAC improves further (three legs); NGAC's spread is larger than Q-learning's.",
    "fig10": "NGAC best in the largest crawler (four legs); Q-learning not much different from "
             "the small spaces.",
    "fig13": "NGAC is comparable to Q-learning on the 4-link arm.",
    "fig14": "NGAC is fairly good on the 8-link arm; its spread is larger in all cases.",
}
NGAC = [label for label in LABELS if label.startswith("ngac")]
TIE = 0.002  # distinction rates this close count as a tie (the sampling error of 10^4 pairs)
LATE = 20  # windows: "late change" = mean of the last LATE windows minus the LATE before
SEEDS = 10  # runs per learner the sweeps aim at (Sec. 5: 10 trials)


def _load(results: Path, figure: str, lengths: Mapping[str, int]) -> dict | None:
    """A figure's summary, or None where it has none of runs of the figure's length
    (``lengths[figure]``: a summary of shorter runs answers nothing). The page reads each
    one once (:func:`write_report`'s ``summaries``)."""
    path = results / f"{figure}.json"
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    if not data.get("labels") or any(entry.get("steps") != lengths[figure]
                                     for entry in data["labels"].values()):
        return None
    return data


def _fmt(entry: dict) -> str:
    return f"{entry['final_mean']:.3f} ± {entry['final_std']:.3f}"


def _best_ngac(labels: dict) -> tuple[str, dict] | None:
    present = [(lb, labels[lb]) for lb in NGAC if lb in labels]
    return max(present, key=lambda kv: kv[1]["final_mean"]) if present else None


def _runs_note(data: dict) -> str:
    counts = sorted({e["runs"] for e in data["labels"].values()})
    return f"n = {'/'.join(map(str, counts))} run(s) per learner"


def _wins(data: dict | None, ngac_should_win: bool) -> tuple[str, str]:
    if data is None:
        return "not run yet", ""
    labels = data["labels"]
    best = _best_ngac(labels)
    if best is None or "qlearning" not in labels:
        return "not run yet", ""
    name, ngac = best
    q = labels["qlearning"]
    random = RANDOM_REWARD.get(data["task"], 0.0)
    if not any(beats_random(data["task"], e["final_mean"], random) for e in (ngac, q)):
        return "no", (f"neither learner learned: none beats the random policy ({random:.3f}) "
                      f"by the pretrained margin, so no win is reproduced; best NGAC ({name}) "
                      f"{_fmt(ngac)}, Q-learning {_fmt(q)} ({_runs_note(data)})")
    ngac_wins = ngac["final_mean"] > q["final_mean"]
    answer = "yes" if ngac_wins == ngac_should_win else "no"
    gap = abs(ngac["final_mean"] - q["final_mean"])
    spread = max(ngac["final_std"], q["final_std"])
    if min(ngac["runs"], q["runs"]) < 2:
        single = [who for who, e in (("NGAC", ngac), ("Q-learning", q)) if e["runs"] < 2]
        answer = f"{answer} (tentative)"
        clear = f"one run of {' and of '.join(single)}, no spread yet"
    else:
        clear = "gap larger than the std" if gap > spread else "gap within one std"
    detail = (f"best NGAC ({name}) {_fmt(ngac)} vs Q-learning {_fmt(q)} "
              f"({clear}; {_runs_note(data)}{_pairs(ngac, q)})")
    return answer, detail


def _pairs(ngac: dict, q: dict) -> str:
    """How often a run of NGAC ended above a run of Q-learning, over all pairs of runs (ties
    count a half; the Mann-Whitney U over the product of the run counts), which one outlying
    run cannot carry as it can a mean. Empty for a summary written before ``finals``."""
    if "finals" not in ngac or "finals" not in q:
        return ""
    above = sum((a > b) + 0.5 * (a == b) for a in ngac["finals"] for b in q["finals"])
    return f"; a run of NGAC above one of Q-learning in {above:g} of " \
           f"{len(ngac['finals']) * len(q['finals'])} pairs"


def _fig2_claim(results: Path) -> tuple[str, str]:
    path = results / "fig2.csv"
    if not path.is_file():
        return "not run yet", ""
    rows = list(csv.DictReader(path.open()))
    parts, answers = [], []
    for dim in ("2", "8"):
        grid = {r["n_features"]: float(r["mean"]) for r in rows
                if r["dim"] == dim and r["method"] == "grid"}
        rand = {r["n_features"]: float(r["mean"]) for r in rows
                if r["dim"] == dim and r["method"] == "random"}
        shared = [n for n in grid if n in rand]
        wins = sum(rand[n] > grid[n] + TIE for n in shared)
        losses = sum(rand[n] < grid[n] - TIE for n in shared)
        ties = len(shared) - wins - losses
        answers.append(losses == 0 and wins > 0)
        parts.append(f"{dim}-D: random better at {wins}, tied at {ties}, worse at {losses} of "
                     f"{len(shared)} equal feature counts")
    return ("yes" if all(answers) else "no"), "; ".join(parts)


def _dimension_claim(summaries: Mapping[str, dict | None]) -> tuple[str, str]:
    crawler = [summaries[f] for f in ("fig7", "fig8", "fig9", "fig10")]
    if any(d is None or "qlearning" not in d["labels"] or _best_ngac(d["labels"]) is None
           for d in crawler):
        return "not run yet", "needs NGAC and Q-learning runs of Fig. 7-10"
    ngac = [_best_ngac(d["labels"])[1]["final_mean"] for d in crawler]
    q = [d["labels"]["qlearning"]["final_mean"] for d in crawler]
    ngac_up = ngac[-1] > ngac[0] and ngac[2] > ngac[0]
    q_flat = not (q[-1] > q[0] and q[2] > q[0])
    detail = (f"best NGAC at 1-4 legs: {', '.join(f'{v:.3f}' for v in ngac)}; "
              f"Q-learning: {', '.join(f'{v:.3f}' for v in q)}")
    answer = "yes" if ngac_up and q_flat else "no"
    if any(min(e["runs"] for e in d["labels"].values()) < 2 for d in crawler):
        answer += " (tentative)"
    return answer, detail


SPREAD_RUNS = 5  # runs per learner before a comparison of spreads counts as settled


def _spread_claim(summaries: Mapping[str, dict | None]) -> tuple[str, str]:
    figures = [f for f in FIGURES if summaries[f] is not None]
    if not figures:
        return "not run yet", ""
    larger, fewest = [], None
    for f in figures:
        labels = summaries[f]["labels"]
        best = _best_ngac(labels)
        runs = min(best[1]["runs"], labels["qlearning"]["runs"]) if (
            best and "qlearning" in labels) else 0
        if runs >= 2:
            larger.append((f, best[1]["final_std"] > labels["qlearning"]["final_std"]))
            fewest = runs if fewest is None else min(fewest, runs)
    if not larger:
        return "not run yet", "needs at least 2 runs per learner"
    count = sum(flag for _, flag in larger)
    detail = (f"NGAC's std over runs larger in {count} of {len(larger)} figures "
              f"({', '.join(f for f, flag in larger if flag) or 'none'}; at least {fewest} runs "
              f"per learner)")
    answer = "yes" if count == len(larger) else "no"
    if len(larger) < len(FIGURES) or fewest < SPREAD_RUNS:  # a std from few runs is noise
        answer += " (tentative)"
    return answer, detail


def _selection_claim(results: Path) -> tuple[str, str]:
    path = results / "bench_selection.json"
    if not path.is_file():
        return "not measured", "run benchmarks/bench_selection.py"
    data = json.loads(path.read_text())
    ratio = float(data["ratio_8d"])
    return ("yes" if ratio >= 1e4 else "no"), f"flat / Gibbs cost at 8-D × 10 cells: {ratio:.3g}×"


def _mean_curves(results: Path, figure: str) -> dict[str, list[tuple[float, float]]]:
    """``label -> [(step, mean over runs)]`` from ``results/<figure>.csv``."""
    path = results / f"{figure}.csv"
    curves: dict[str, list[tuple[float, float]]] = {}
    if path.is_file():
        for row in csv.DictReader(path.open()):
            curves.setdefault(row["label"], []).append((float(row["step"]), float(row["mean"])))
    return curves


def _late_change(curve: list[tuple[float, float]]) -> float:
    """Mean of the last ``LATE`` windows of a mean curve minus the ``LATE`` before (NaN if the
    curve is shorter): how much it still moved at the end of training."""
    if len(curve) < 2 * LATE:
        return float("nan")
    values = [m for _, m in curve]
    return (sum(values[-LATE:]) - sum(values[-2 * LATE:-LATE])) / LATE


def _short_runs(results: Path, lengths: Mapping[str, int]) -> dict[str, int]:
    """Per figure, its finished runs shorter than the figure's length (still to reach it)."""
    short = {}
    for figure, steps in lengths.items():
        folder = results / figure / "runs"
        if folder.is_dir():
            short[figure] = sum(1 for path in folder.glob("*_seed*.csv")
                                if last_step(path) < steps)
    return short


def _extending(short: Mapping[str, int], figures: Iterable[str]) -> str:
    """What :func:`_short_runs` found for ``figures``, in words: "fig9: 17 run(s) at fewer
    steps"."""
    return ", ".join(f"{figure}: {short[figure]} run(s) at fewer steps" for figure in figures
                     if short.get(figure))


def _status(results: Path, lengths: Mapping[str, int], summaries: Mapping[str, dict | None],
            extending: str) -> list[str]:
    """The sweep's progress, its run time, and which mean curves still moved at the end
    (``extending``: what :func:`_extending` says of the shorter runs)."""
    done, seconds, steps_done, moving = 0, 0.0, 0.0, []
    for figure in FIGURES:
        data = summaries[figure]
        if data is None:
            continue
        curves = _mean_curves(results, figure)
        for label, entry in data["labels"].items():
            done += entry["runs"]
            seconds += entry["run_seconds"]
            steps_done += entry["runs"] * entry["steps"]
            change = _late_change(curves.get(label, []))
            if change == change and entry["runs"] >= 2 and abs(change) > entry["final_std"]:
                moving.append(f"{figure} {label} ({change:+.3f})")
    total = SEEDS * len(LABELS) * len(FIGURES)
    per_run = seconds / done / 60 if done else float("nan")
    # the whole sweep at the finished runs' time per decision step (runs differ in length)
    total_steps = SEEDS * len(LABELS) * sum(lengths[f] for f in FIGURES)
    whole = seconds / steps_done * total_steps / 7200 if steps_done else float("nan")
    sweep = f"the whole sweep ({total_steps / 1e6:.0f}M decision steps)"
    wall = (f" for {sweep}." if done == total  # finished: no projection left to make
            else f", and {sweep} about {whole:.1f} h at the same time per step.")
    return [
        "## Sweep status and run time", "",
        f"{done} of {total} runs finished ({SEEDS} seeds × {len(LABELS)} learners × "
        f"{len(FIGURES)} figures). Their run times sum to {seconds / 3600:.1f} h of one worker "
        f"({per_run:.1f} min per run, with two workers sharing the 2-core machine and other "
        f"work); with both cores that is about {seconds / 7200:.1f} h of wall time{wall}"
        if done else f"0 of {total} runs finished.",
        "",
        f"Run length: {describe_lengths(dict(lengths))} decision steps per run; why: "
        "docs/training.md (*Run length*). A figure's table counts only runs of its length "
        f"(shorter ones, still to be extended or rerun: {extending or 'none'}). "
        f"*Late change* in the tables below is the mean curve's average over its last {LATE} "
        f"windows minus its average over the {LATE} before; curves whose late change exceeds "
        "their spread over runs (std at the end, 2+ runs) were still moving when training "
        "stopped: "
        f"{', '.join(moving) if moving else 'none'}.",
        "",
    ]


def _longer(results: Path, link: str) -> list[str]:
    """The runs trained past the sweep's length (``results/long``): their end-of-training
    reward at every 100,000 steps."""
    curves = read_long(results)
    if not curves:
        return []
    length = 100_000  # a column every 100k steps
    marks = sorted({int(r["step"]) for rows in curves.values() for r in rows
                    if int(r["step"]) % length == 0})
    lines = ["## Longer runs", "",
             "Single runs trained past 100,000 steps, the sweep's first length (`python -m "
             "rrcc_torch.trainers.paper.longer`: each is `rrcc train ... --steps N` with a "
             "sweep run's settings, extended exactly from the sweep's 100,000-step checkpoint; "
             "they decided the run lengths, docs/training.md *Run length*). Each cell: the "
             "run's average over its 5 windows before that step.", "",
             f"![longer runs]({link}/long.png)", "",
             "| run | " + " | ".join(f"{m:,} steps" for m in marks) + " | last (at step) |",
             "| --- | " + " | ".join("---:" for _ in marks) + " | ---: |"]
    for name, rows in curves.items():
        cells = []
        for mark in marks:
            upto = sum(1 for r in rows if r["step"] <= mark)
            reached = upto > 0 and rows[upto - 1]["step"] == mark
            cells.append(f"{tail_mean(rows, upto):.3f}" if reached else "")
        cells.append(f"{tail_mean(rows):.3f} ({int(rows[-1]['step']):,})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def write_report(results: str | Path = "results", out: str | Path = "docs/results.md",
                 refresh: bool = True, readme: str | Path | None = None,
                 lengths: Mapping[str, int] | None = None,
                 log: Callable[[str], None] = print) -> Path:
    """Aggregate the finished runs (``refresh``) and write the results page; a figure counts
    the runs of its length (``lengths``, default :data:`DEFAULT_STEPS`). A figure without runs
    of its length keeps its files, and ``log`` says so (see :func:`aggregate`)."""
    lengths = {**DEFAULT_STEPS, **(lengths or {})}
    results, out = Path(results), Path(out)
    link = os.path.relpath(results, out.parent)  # image links from the page to the results
    if refresh:
        for figure in FIGURES:  # only runs of the figure's length count (DEFAULT_STEPS)
            if (results / figure / "runs").is_dir():
                aggregate(figure, results, steps=lengths[figure], log=log)
    lines = [
        "# Results",
        "",
        f"Generated by `rrcc paper report --results {results} "
        f"--out {out}` from `{results}/` (do not edit by hand). Curves: average reward per "
        "decision step over windows of 1000 steps, mean ± std "
        "over runs (everywhere on this page: the population std, dividing by n); *end of "
        "training* is each run's average over its last 5 windows, then "
        "mean ± std over runs (the claims are judged on it); *whole-run mean* averages the mean "
        "curve over all windows (it rewards fast early learning). A win claim is answered "
        "by the means; beside them, *pairs* counts the pairs (one NGAC run, one Q-learning "
        "run) in which the NGAC run ended higher, ties a half, which one outlying run cannot "
        "carry. Sweeps: "
        "`rrcc reproduce curves --seeds 10 --workers 2` "
        "(resumable; the page states how many runs have finished).",
        "",
        "## Claims",
        "",
        "| claim (paper) | reproduced? | numbers |",
        "| --- | --- | --- |",
    ]
    summaries = {figure: _load(results, figure, lengths) for figure in FIGURES}
    crawlers = ("fig7", "fig8", "fig9", "fig10")
    claims = [  # (claim, (answer, numbers), the sweep figures it reads)
        ("random coding distinguishes nearby inputs better than a grid (Fig. 2)",
         _fig2_claim(results), ()),
        ("Q-learning wins with 1 leg (Fig. 7)", _wins(summaries["fig7"], False), ("fig7",)),
        ("NGAC wins with 3 legs (Fig. 9)", _wins(summaries["fig9"], True), ("fig9",)),
        ("NGAC wins with 4 legs (Fig. 10)", _wins(summaries["fig10"], True), ("fig10",)),
        ("NGAC wins with 8 links (Fig. 14)", _wins(summaries["fig14"], True), ("fig14",)),
        ("NGAC improves with dimension while Q-learning does not (Fig. 7-10)",
         _dimension_claim(summaries), crawlers),
        ("NGAC's spread is larger", _spread_claim(summaries), tuple(FIGURES)),
        ("Gibbs sampling costs ≥ 10⁴ × less than flat selection at 8-D × 10 cells",
         _selection_claim(results), ()),
    ]
    short = _short_runs(results, lengths)  # read once, named per claim
    extending = _extending(short, lengths)
    for claim, (answer, detail), figures in claims:
        waiting = _extending(short, figures)
        if answer == "not run yet" and waiting:
            answer = "in progress"
            detail = f"waits for runs of the full length ({waiting}; see *Sweep status* below)"
        elif waiting:
            detail += f"; still to come at the full length: {waiting}"
        lines.append(f"| {claim} | **{answer}** | {detail} |")
    claims_table = lines[-(len(claims) + 2):]
    lines += ["", *_status(results, lengths, summaries, extending), *_longer(results, link)]
    if (results / "fig2.png").is_file():  # drawn by rrcc reproduce fig2
        lines += ["## Fig. 2: distinction rate", "", f"![Fig. 2]({link}/fig2.png)", ""]
    for fig, name in REACH_FIGURES.items():
        if (results / f"{fig}.png").is_file():
            lines += [f"## {fig}: a learned reach of the {name} arm", "",
                      "Paper: the best solutions take three decisions: curl, rotate, extend. "
                      f"Ours: `rrcc reproduce {fig} --results results` (the shipped {name} "
                      "policy; the title says how many decisions it took).", "",
                      f"![{fig}]({link}/{fig}.png)", ""]
    for figure, task in FIGURES.items():
        data = summaries[figure]
        lines += [f"## {figure}: {task}", "", f"Paper: {PAPER[figure]}", ""]
        if data is None:
            folder = results / figure / "runs"
            short = sum(1 for path in folder.glob("*_seed*.csv")) if folder.is_dir() else 0
            lines += [f"No run has reached {lengths[figure]:,} steps yet ({short} shorter "
                      "run(s) still to be extended or rerun)." if short else "Not run yet.", ""]
            continue
        lines += [f"![{figure}]({link}/{figure}.png)", "",
                  "| learner | runs | steps | end of training | whole-run mean "
                  "| lowest window mean (at step) | late change | run time (s, summed) |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        curves = _mean_curves(results, figure)
        for label, entry in data["labels"].items():
            curve = curves.get(label, [(0.0, float("nan"))])
            low_step, low = min(curve, key=lambda r: r[1])
            whole = sum(m for _, m in curve) / len(curve)  # area under the mean curve
            lines.append(f"| {label} | {entry['runs']} | {int(entry['steps'])} | {_fmt(entry)} "
                         f"| {whole:.3f} | {low:.3f} ({int(low_step)}) "
                         f"| {_late_change(curve):+.3f} | {entry['run_seconds']:.0f} |")
        total = sum(e["run_seconds"] for e in data["labels"].values())
        lines += ["", f"Summed run time of the finished runs: {total / 3600:.2f} h of one core.",
                  ""]
        if task.startswith("arm"):
            lines += ["Single runs' curves can drop to 0 goals for a few windows, late in "
                      "training too, or for the rest of the run: the arm wedged beside the "
                      "obstacles, where the targets the policy prefers collide on the first "
                      "substep (docs/training.md, *Zero windows on the arms*).", ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    if readme is not None:
        _update_readme(Path(readme), claims_table, os.path.relpath(out, Path(readme).parent),
                       results)
    return out


def _update_readme(readme: Path, claims_table: list[str], page: str, results: Path) -> None:
    """Replace the README's block between ``<!-- results -->`` and ``<!-- /results -->``."""
    text = readme.read_text()
    start, end = "<!-- results -->", "<!-- /results -->"
    if start not in text or end not in text:
        return
    head, rest = text.split(start, 1)
    _, tail = rest.split(end, 1)
    figures = [f for f in ("fig7", "fig10") if (results / f"{f}.png").is_file()]
    images = [f"![{f}]({os.path.relpath(results / f'{f}.png', readme.parent)})" for f in figures]
    block = [start, f"From [{page}]({page}) (`rrcc paper report "
             "--readme README.md`):", "", *claims_table, "", *images, end]
    readme.write_text(head + "\n".join(block) + tail)
