"""Reading observation specs as the coding's box: bounded, unbounded with given bounds, or
bounds estimated from a warm-up of random steps (a MuJoCo env with no code of the user's)."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase, GymEnv

from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss
from rrcc_torch.specs import bounds_from_spec, estimate_bounds

SPEC = Composite(x=Unbounded(shape=(2,)), y=Bounded(0.0, 1.0, shape=(1,)))
ACTION = Bounded(-1.0, 1.0, shape=(2,))


def test_an_unbounded_entry_is_coded_in_the_bounds_given_for_it():
    keys, low, high, cells = bounds_from_spec(SPEC, 10, bounds={"x": (-3.0, [3.0, 5.0])})
    assert keys == ["x", "y"] and low == [-3.0, -3.0, 0.0] and high == [3.0, 5.0, 1.0]
    policy = GibbsBoltzmannPolicy.from_specs(SPEC, ACTION, cells=10, seed=0,
                                             observation_bounds={"x": (-3.0, [3.0, 5.0])})
    assert policy.state_coding.high.tolist() == [3.0, 5.0, 1.0]
    td = TensorDict({"x": torch.tensor([[100.0, -100.0]]), "y": torch.rand(1, 1)}, [1])
    far = policy.state_coding.cell_index(policy.observation(td))  # outside: boundary cells
    assert far[0, :2].tolist() == [9, 0]


@pytest.mark.parametrize("bounds, message", [
    ({"x": (-1.0, [1.0, 2.0, 3.0])}, "must hold one value or 2 values"),
    ({"x": (1.0, -1.0)}, "high > low"),
    ({"x": (-float("inf"), 1.0)}, "must be finite"),
    ({"x": -1.0}, "must be a pair (low, high)"),
    ({"z": (-1.0, 1.0)}, "name entries that the policy does not read: ['z']"),
])
def test_bad_observation_bounds_are_refused_naming_the_entry(bounds, message):
    with pytest.raises(ValueError) as info:
        GibbsBoltzmannPolicy.from_specs(SPEC, ACTION, cells=10, observation_bounds=bounds)
    assert message in str(info.value)


def test_an_unbounded_entry_without_bounds_names_the_two_ways_to_give_them():
    with pytest.raises(ValueError, match=r"pass observation_bounds=\{'x': \(low, high\)\}.*"
                                         r"from_env"):
        GibbsBoltzmannPolicy.from_specs(SPEC, ACTION, cells=10)


def test_an_unbounded_action_spec_names_action_bounds_and_takes_them():
    with pytest.raises(ValueError, match=r"pass action_bounds=\(low, high\)"):
        GibbsBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(1,)), Unbounded(shape=(2,)))
    policy = GibbsBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(1,)),
                                             Unbounded(shape=(2,)), cells=4,
                                             action_bounds=(-2.0, 2.0))
    assert policy.action_coding.low.tolist() == [-2.0, -2.0]


def test_from_env_codes_a_mujoco_env_and_learns_from_its_float64_observations():
    estimates = []
    for _ in range(2):  # the same env seed and warm-up seed give the same box
        env = GymEnv("Swimmer-v5")  # 8 unbounded float64 entries
        env.set_seed(0)
        state = torch.get_rng_state()
        estimates.append(estimate_bounds(env, steps=300, seed=1))
        assert torch.equal(torch.get_rng_state(), state)  # its own random stream
        env.close()
    assert estimates[0] == estimates[1] and list(estimates[0]) == ["observation"]
    env = GymEnv("Swimmer-v5")
    policy = GibbsBoltzmannPolicy.from_env(env, cells=10, seed=0, warmup_steps=300)
    low, high = policy.state_coding.low, policy.state_coding.high
    assert bool((high > low).all()) and len(low) == 8
    rollout = env.rollout(50, policy)
    seen = rollout["observation"].float()
    assert bool(((seen >= low) & (seen <= high)).float().mean() > 0.9)  # the box covers them
    loss = NGACLoss(policy)
    out = loss.step(rollout[:1], 0.001)  # float64 observations, no wrapper
    assert torch.isfinite(out["td_error"])
    env.close()


class _NaNEnv(EnvBase):
    """An env whose unbounded observation turns NaN at its third step."""

    def __init__(self):
        super().__init__()
        self.observation_spec = Composite(observation=Unbounded(shape=(1,)))
        self.action_spec = Bounded(-1.0, 1.0, shape=(1,))
        self.reward_spec = Unbounded(shape=(1,))
        self.t = 0

    def _reset(self, tensordict):
        self.t = 0
        return TensorDict({"observation": torch.zeros(1)}, [])

    def _step(self, tensordict):
        self.t += 1
        value = float("nan") if self.t == 3 else float(self.t)
        return TensorDict({"observation": torch.tensor([value]), "reward": torch.zeros(1),
                           "done": torch.zeros(1, dtype=torch.bool),
                           "terminated": torch.zeros(1, dtype=torch.bool)}, [])

    def _set_seed(self, seed):
        return seed


def test_nan_in_a_warm_up_observation_is_a_clear_error():
    with pytest.raises(ValueError, match=r"warm-up observation 'observation' is NaN or "
                                         r"infinite at step 3"):
        GibbsBoltzmannPolicy.from_env(_NaNEnv(), cells=4, warmup_steps=10)
