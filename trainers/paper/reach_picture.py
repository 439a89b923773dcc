"""Fig. 11-12: a learned reach of the redundant arm, one panel per decision step.

    rrcc reproduce fig11 --results results    # arm-4
    rrcc reproduce fig12 --results results    # arm-8

The pretrained policy acts (sampling, as during training) from the start pose until the tip
reaches the goal or ``max_steps`` decisions pass; each panel is the env's own render of the
pose at a decision point, as the paper's figures mark the decision poses.
"""

from __future__ import annotations

from pathlib import Path

import torch

from rrcc_torch.trainers.evaluate import load_pretrained, task_of
from rrcc_torch.trainers.tasks import get_task

__all__ = ["reach_picture"]


def reach_picture(name: str, out: str | Path, max_steps: int = 12, seed: int = 0,
                  tries: int = 20) -> tuple[Path, int]:
    """Render the shortest of ``tries`` reaching episodes; returns the path and its length."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    task = get_task(task_of(name))
    policy = load_pretrained(name)
    policy.generator.manual_seed(seed)
    best: list | None = None
    env = task.env(seed)
    for _ in range(tries):
        td = env.reset()
        frames = [env.render()]
        with torch.no_grad():
            for _ in range(max_steps):
                td = policy(td)
                td = env.step(td)["next"]
                frames.append(env.render())
                if bool(td["terminated"]):
                    break
        reached = bool(td["terminated"])
        if reached and (best is None or len(frames) < len(best)):
            best = frames
    env.close()
    frames = best or frames
    fig, axes = plt.subplots(1, len(frames), figsize=(2.4 * len(frames), 2.6), squeeze=False)
    for i, (ax, frame) in enumerate(zip(axes[0], frames, strict=True)):
        ax.imshow(frame)
        ax.axis("off")
        ax.set_title("start" if i == 0 else f"decision {i}", fontsize=9)
    status = f"goal reached in {len(frames) - 1} decisions" if best else \
        f"goal not reached in {tries} tries of {max_steps} decisions"
    fig.suptitle(f"{name}: {status}", fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out, (len(frames) - 1) if best else -1
