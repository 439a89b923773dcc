"""Learning-curve plots: average reward per window against decision steps; over several runs, the
mean as a line and ±1 std (population, over runs) as a shaded band."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plot_curve", "plot_curves"]


def plot_curve(rows: Sequence[Mapping[str, float]], path: str | Path, title: str = "",
               ylabel: str = "average reward per decision step") -> Path:
    """One run's curve: ``avg_reward`` against ``step``."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot([r["step"] for r in rows], [r["avg_reward"] for r in rows], lw=1.4)
    ax.set_xlabel("decision steps")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_curves(series: Mapping[str, tuple[list[float], list[float], list[float]]],
                path: str | Path, title: str = "",
                ylabel: str = "average reward per decision step") -> Path:
    """Several labelled curves ``label -> (steps, mean, std)``: each mean as a line, ±1 std
    around it as a shaded band of the same colour."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, (steps, mean, std) in series.items():
        (line,) = ax.plot(steps, mean, label=label, lw=1.4)
        low = [m - s for m, s in zip(mean, std, strict=True)]
        high = [m + s for m, s in zip(mean, std, strict=True)]
        ax.fill_between(steps, low, high, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("decision steps")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
