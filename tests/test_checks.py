"""Bad arguments and bad input to the core modules get errors that name the problem."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from rrcc_torch import (
    GibbsBoltzmannPolicy,
    NGACLoss,
    QBoltzmannPolicy,
    QLearningLoss,
    RectangularCoarseCoding,
)

NAN = float("nan")
CODING = {"low": [0.0, 0.0], "high": [1.0, 1.0], "n_features": 20, "cells": 10, "seed": 0}


def make_policy(cls=GibbsBoltzmannPolicy, **kwargs):
    return cls.from_specs(Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)),
                          cells=10, seed=0, **kwargs)


def transition(policy, batch: int = 4) -> TensorDict:
    td = policy(TensorDict({"observation": torch.rand(batch, 3)}, [batch]))
    td["next"] = TensorDict({"observation": torch.rand(batch, 3), "reward": torch.ones(batch, 1),
                             "done": torch.zeros(batch, 1, dtype=torch.bool),
                             "terminated": torch.zeros(batch, 1, dtype=torch.bool)}, [batch])
    return td


@pytest.mark.parametrize("bad,match", [
    ({"n_features": 2.5}, "n_features must be an int >= 1, got 2.5"),
    ({"n_features": "200"}, "n_features must be an int"),
    ({"cells": 2.5}, "cells must hold whole numbers"),
    ({"max_sensitive": 1.5}, r"max_sensitive must be an int in \[1, 2\]"),
    ({"complement": "no"}, "complement must be True or False"),
    ({"activation": NAN}, "activation must be a finite number > 0 and < 1"),
    ({"seed": 1.5}, r"seed must be an int in \[0, 2\*\*64 - 1\], got 1.5"),
    ({"seed": -1}, r"seed must be an int in \[0, 2\*\*64 - 1\]"),
])
def test_coding_arguments_are_checked_not_truncated(bad, match) -> None:
    with pytest.raises(ValueError, match=match):
        RectangularCoarseCoding(**{**CODING, **bad})


def test_coding_names_a_non_tensor_input_and_ignores_requires_grad() -> None:
    coding = RectangularCoarseCoding(**CODING)
    with pytest.raises(ValueError, match="input must be a torch.Tensor, got list"):
        coding([[0.0, 0.0]])
    x = torch.rand(3, 2)
    assert torch.equal(coding(x.clone().requires_grad_()), coding(x))


@pytest.mark.parametrize("cls,bad,match", [
    (GibbsBoltzmannPolicy, {"mode_starts": 0}, "mode_starts must be an int >= 1, got 0"),
    (GibbsBoltzmannPolicy, {"mode_starts": -1}, "mode_starts must be an int >= 1"),
    (GibbsBoltzmannPolicy, {"sweeps": 2.5}, "sweeps must be an int >= 1, got 2.5"),
    (GibbsBoltzmannPolicy, {"warm_start": "no"}, "warm_start must be True or False"),
    (GibbsBoltzmannPolicy, {"theta_init": NAN}, "theta_init must be a finite number"),
    (QBoltzmannPolicy, {"temperature": NAN}, "temperature must be a finite number > 0"),
    (QBoltzmannPolicy, {"min_width": -1.0}, "min_width must be a finite number > 0"),
    (QBoltzmannPolicy, {"n_width_actions": 2.5}, "n_width_actions must be an int >= 1"),
    (QBoltzmannPolicy, {"q_init": NAN}, "q_init must be a finite number"),
])
def test_policy_arguments_are_checked(cls, bad, match) -> None:
    with pytest.raises(ValueError, match=match):
        make_policy(cls, **bad)


def test_greedy_actions_stay_in_the_action_box() -> None:
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    policy = make_policy(mode_starts=1)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        action = policy(TensorDict({"observation": torch.rand(5, 3)}, [5]))["action"]
    assert action.abs().max() <= 1.0


def test_observation_batch_beyond_the_tensordicts_batch_is_named() -> None:
    policy = make_policy()
    with pytest.raises(ValueError, match=r"24 values per element of the tensordict's batch \(\)"):
        policy(TensorDict({"observation": torch.rand(8, 3)}, []))


def test_policy_acts_on_an_empty_batch() -> None:
    td = make_policy()(TensorDict({"observation": torch.rand(0, 3)}, [0]))
    assert td["action"].shape == (0, 2) and td["action_cells"].shape == (0, 2)


def test_warm_start_restarts_the_chains_when_the_batch_shape_changes(monkeypatch) -> None:
    policy = make_policy(warm_start=True)
    starts = []
    sample = policy.gibbs.sample

    def spy(v, scale, sweeps, start, generator):
        starts.append(None if start is None else tuple(start.shape))
        return sample(v, scale, sweeps, start, generator)

    monkeypatch.setattr(policy.gibbs, "sample", spy)
    for shape in ([4, 5], [4, 5], [5, 4]):
        policy(TensorDict({"observation": torch.rand(*shape, 3)}, shape))
    assert starts == [None, (20, 2), None]


@pytest.mark.parametrize("cls,bad,match", [
    (NGACLoss, {"alpha": NAN}, "alpha must be a finite number > 0"),
    (NGACLoss, {"alpha": float("inf")}, "alpha must be a finite number > 0"),
    (NGACLoss, {"gamma": NAN}, "gamma must be a finite number >= 0 and <= 1"),
    (NGACLoss, {"v_init": NAN}, "v_init must be a finite number"),
    (QLearningLoss, {"n_max_starts": -1}, "n_max_starts must be an int >= 0"),
    (QLearningLoss, {"max_sweeps": 0}, "max_sweeps must be an int >= 1"),
])
def test_loss_arguments_are_checked(cls, bad, match) -> None:
    policy = make_policy(QBoltzmannPolicy if cls is QLearningLoss else GibbsBoltzmannPolicy)
    with pytest.raises(ValueError, match=match):
        cls(policy, **bad)


@pytest.mark.parametrize("alpha_p", [NAN, -1.0, "0.001"])
def test_ngac_actor_step_must_be_finite_and_not_negative(alpha_p) -> None:
    loss = NGACLoss(make_policy())
    td = transition(loss.actor_network)
    with pytest.raises(ValueError, match="alpha_p must be a finite number >= 0"):
        loss.step(td, alpha_p)
    with pytest.raises(ValueError, match="alpha_p must be a finite number >= 0"):
        loss.make_optimizer(alpha_p)


def _cells(value: torch.Tensor):
    return lambda td: td.set("action_cells", value)


@pytest.mark.parametrize("cls", [NGACLoss, QLearningLoss])
@pytest.mark.parametrize("corrupt,error,match", [
    (_cells(torch.full((4, 2), 50)), ValueError, "outside"),
    (_cells(torch.full((4, 2), -1)), ValueError, "outside"),
    (_cells(torch.zeros(4, 2)), ValueError, "integer cell indices"),
    (lambda td: td.set("action_cells", torch.zeros(4, 3, dtype=torch.long), inplace=False),
     ValueError, r"shape \[\*batch, 2\]"),
    (lambda td: td["next"].set("reward", torch.ones(4, 2)), ValueError,
     "one value per transition"),
    (lambda td: td["next"].del_("reward"), KeyError, "reward"),
    (lambda td: td["next"].exclude("done", "terminated", inplace=True), KeyError, "done"),
])
def test_losses_reject_corrupt_transitions(cls, corrupt, error, match) -> None:
    policy = make_policy(QBoltzmannPolicy if cls is QLearningLoss else GibbsBoltzmannPolicy)
    loss = cls(policy)
    td = transition(policy)
    corrupt(td)
    for run in (loss, loss.step):
        with pytest.raises(error, match=match):
            run(td)


def test_losses_refuse_an_empty_batch() -> None:
    loss = NGACLoss(make_policy())
    with pytest.raises(ValueError, match="batch is empty"):
        loss.step(transition(loss.actor_network, batch=0))


def test_advantage_takes_any_batch_shape() -> None:
    loss = NGACLoss(make_policy())
    torch.nn.init.normal_(loss.advantage_weights)
    s = torch.randint(0, 40, (2, 3, 20))
    a = torch.randint(0, 40, (2, 3, 20))
    flat = loss.advantage(s.reshape(6, 20), a.reshape(6, 20))
    assert torch.allclose(loss.advantage(s, a), flat.reshape(2, 3))
    assert torch.allclose(loss.advantage(s[0, 0], a[0, 0]), flat[0])


@pytest.mark.parametrize("cls", [NGACLoss, QLearningLoss])
@pytest.mark.parametrize("shape", [[1], [5], [2, 3]])
def test_the_numpy_transition_reads_what_the_plain_path_reads(cls, shape, monkeypatch) -> None:
    from torchrl.data import Binary, Composite

    spec = Composite(angles=Bounded(-1.0, 1.0, shape=(4,)), touch=Binary(n=2,
                                                                       dtype=torch.float32))
    policy_cls = QBoltzmannPolicy if cls is QLearningLoss else GibbsBoltzmannPolicy
    policy = policy_cls.from_specs(spec, Bounded(-1.0, 1.0, shape=(3,)), cells=10, seed=0)
    loss = cls(policy)
    obs = {"angles": torch.rand(*shape, 4) * 2 - 1,
           "touch": torch.randint(0, 2, (*shape, 2)).float()}
    td = policy(TensorDict(obs, shape))
    td["next"] = TensorDict({"angles": torch.rand(*shape, 4), "touch": torch.ones(*shape, 2),
                             "reward": torch.randn(*shape, 1, dtype=torch.float64),
                             "done": torch.zeros(*shape, 1, dtype=torch.bool),
                             "terminated": torch.rand(*shape, 1) < 0.5}, shape)
    fast = policy.backend.transition(loss, td)
    assert fast is not None  # this batch takes the NumPy path
    policy.use_backend("torch")
    plain = loss.transition(td)
    for name, a, b in zip(fast._fields, fast, plain, strict=True):
        assert a.dtype == b.dtype and torch.equal(a, b), name


def test_codings_and_policy_take_any_torch_seed_and_from_specs_any_documented_one() -> None:
    RectangularCoarseCoding(**{**CODING, "seed": 2**64 - 1})
    with pytest.raises(ValueError, match=r"seed must be an int in \[0, 2\*\*64 - 1\]"):
        RectangularCoarseCoding(**{**CODING, "seed": 2**64})
    policy = GibbsBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(3,)),
                                             Bounded(-1.0, 1.0, shape=(2,)), cells=10,
                                             seed=2**62)  # codings seeded 3 * 2**62 + k
    assert policy(TensorDict({"observation": torch.rand(3)}, []))["action_cells"].shape == (2,)
    with pytest.raises(ValueError, match=r"seed must be an int in \[0, 2\*\*62\]"):
        GibbsBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(3,)),
                                        Bounded(-1.0, 1.0, shape=(2,)), seed=2**62 + 1)
