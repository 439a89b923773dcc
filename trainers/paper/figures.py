"""The paper's figures that the ``rrcc reproduce`` command redraws: one registry, read by the
CLI, the sweeps and the results page (torch-free, so ``rrcc --help`` stays fast)."""

from __future__ import annotations

__all__ = ["CURVE_FIGURES", "DEFAULT_STEPS", "FIGURES", "FIGURE_CHOICES", "LABELS",
           "REACH_FIGURES", "TAIL", "WINDOW", "describe_lengths"]

# the learning-curve figures (Sec. 5): figure -> task
FIGURES: dict[str, str] = {
    "fig7": "crawler-1", "fig8": "crawler-2", "fig9": "crawler-3", "fig10": "crawler-4",
    "fig13": "arm-4", "fig14": "arm-8",
}
# decision steps per run (docs/training.md, *Run length*, says why): 300k where single runs
# extended past 100k took off there or kept rising and flattened by 200k-300k (crawler-2, -3,
# -4, arm-4; arm-8 still rising at 300k); 100k for crawler-1, whose curves are flat by 60k
DEFAULT_STEPS: dict[str, int] = {fig: 300_000 for fig in FIGURES}
DEFAULT_STEPS["fig7"] = 100_000
WINDOW = 1000  # decision steps per curve point; a run's steps must be a multiple of it
TAIL = 5  # windows averaged per run for the end-of-training numbers (5 x 1000 steps)
# the paper's four learners: NGAC at three actor steps, and Q-learning (Sec. 5.1)
LABELS: dict[str, tuple[str, float]] = {
    "ngac-0.001": ("ngac", 0.001),
    "qlearning": ("qlearning", 0.001),
    "ngac-0.0005": ("ngac", 0.0005),
    "ngac-0.00025": ("ngac", 0.00025),
}
REACH_FIGURES: dict[str, str] = {"fig11": "arm-4", "fig12": "arm-8"}  # a learned reach
CURVE_FIGURES = "curves"  # every learning-curve figure, interleaved seed by seed
FIGURE_CHOICES = sorted(["fig2", *FIGURES, *REACH_FIGURES], key=lambda f: int(f[3:])) + [
    CURVE_FIGURES]


def describe_lengths(lengths: dict[str, int] | None = None, sep: str = ",") -> str:
    """Run lengths in words: the common one, then the others, e.g. "300,000 (100,000 for
    fig7)" (``sep=""``: the numbers without thousands separators)."""
    lengths = DEFAULT_STEPS if lengths is None else lengths
    values = list(lengths.values())
    common = max(set(values), key=values.count)
    other = [f"{steps:{sep}} for {fig}" for fig, steps in lengths.items() if steps != common]
    return f"{common:{sep}}" + (f" ({', '.join(other)})" if other else "")
