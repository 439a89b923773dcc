"""The README's demo visibly learns."""

from rrcc_torch.demo import run_demo


def test_demo_average_reward_rises_well_above_the_random_policy():
    lines: list[str] = []
    result = run_demo(steps=5000, seed=0, window=1000, log=lines.append)
    random_reward = result["random"][0]
    windows = result["ngac"]
    assert len(windows) == 5 and len(lines) == 7
    assert windows[0] < 2 * random_reward  # it starts near random ...
    assert windows[-1] > 2.5 * random_reward  # ... and ends well above it
