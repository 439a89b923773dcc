"""Learning-curve plots in the paper's style (average reward per window, error bars = std)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

__all__ = ["plot_curve", "plot_curves"]


def plot_curve(rows: Sequence[Mapping[str, float]], path: str | Path, title: str = "") -> Path:
    """One run's curve: ``avg_reward`` against ``step``."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot([r["step"] for r in rows], [r["avg_reward"] for r in rows], marker="o", ms=3)
    ax.set_xlabel("decision steps")
    ax.set_ylabel("average reward per step")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_curves(series: Mapping[str, tuple[list[float], list[float], list[float]]],
                path: str | Path, title: str = "", ylabel: str = "average reward per step"
                ) -> Path:
    """Several labelled curves ``label -> (steps, mean, std)`` with std error bars."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for label, (steps, mean, std) in series.items():
        ax.errorbar(steps, mean, yerr=std, label=label, capsize=2, marker="o", ms=3, lw=1.2)
    ax.set_xlabel("decision steps")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
