"""The policy and losses on batched or transformed envs' specs, in other processes, and on bad
input: what a TorchRL user plugs them into beyond one plain env."""

import copy

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.collectors import MultiSyncCollector
from torchrl.data import Bounded, Composite, MultiCategorical
from torchrl.envs import Compose, InitTracker, RewardSum, StepCounter, TransformedEnv

from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss, QBoltzmannPolicy, QLearningLoss
from rrcc_torch.envs import ArmBatchEnv, ArmEnv
from rrcc_torch.toy import TargetEnv

OBS = Bounded(0.0, 1.0, shape=(3,))
ACT = Bounded(-1.0, 1.0, shape=(2,))


def _same_codings(a: GibbsBoltzmannPolicy, b: GibbsBoltzmannPolicy) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a.state_dict().values(),
                                                  b.state_dict().values(), strict=True))


def test_a_batched_envs_specs_give_the_same_policy_as_one_envs():
    one, batched = ArmEnv(links=4), ArmBatchEnv(links=4, num_envs=3)
    try:
        single = GibbsBoltzmannPolicy.from_specs(one.observation_spec, one.action_spec,
                                                 cells=10, seed=0)
        policy = GibbsBoltzmannPolicy.from_specs(batched.observation_spec, batched.action_spec,
                                                 cells=10, seed=0)
        assert policy.state_coding.in_dim == 4 and policy.action_dim == 4
        assert _same_codings(single, policy)
        rollout = batched.rollout(3, policy)
        assert rollout["action_cells"].shape == (3, 3, 4)
        # the full action spec (a Composite of the batch's shape) works too
        again = GibbsBoltzmannPolicy.from_specs(batched.observation_spec,
                                                batched.full_action_spec, cells=10, seed=0)
        assert _same_codings(single, again)
    finally:
        one.close()
        batched.close()


def test_bounds_that_differ_across_a_specs_batch_are_refused():
    low = torch.tensor([[0.0, 0.0], [0.0, 1.0]])
    obs = Composite(observation=Bounded(low, low + 1.0, shape=(2, 2)), shape=(2,))
    with pytest.raises(ValueError, match="differ across the spec's batch"):
        GibbsBoltzmannPolicy.from_specs(obs, Bounded(-1.0, 1.0, shape=(2, 2)), cells=10)


def test_the_action_is_written_in_the_action_specs_dtype():
    act = Bounded(-1.0, 1.0, shape=(2,), dtype=torch.float64)
    policy = GibbsBoltzmannPolicy.from_specs(OBS, act, cells=10, seed=0)
    td = policy(TensorDict({"observation": torch.rand(5, 3)}, [5]))
    assert td["action"].dtype == torch.float64
    assert act.is_in(td["action"][0])


@pytest.mark.parametrize(("spec", "match"), [
    (Bounded(0, 5, shape=(2,), dtype=torch.int64), "floating-point target values"),
    (Bounded(-1.0, 1.0, shape=(2, 2)), r"shape \[\*batch, d\]"),
])
def test_integer_or_matrix_action_specs_are_refused(spec, match):
    with pytest.raises(ValueError, match=match):
        GibbsBoltzmannPolicy.from_specs(OBS, spec, cells=10)


def test_the_bookkeeping_of_torchrls_transforms_is_not_state():
    base = TargetEnv(dim=2, seed=0)
    env = TransformedEnv(TargetEnv(dim=2, seed=0),
                         Compose(StepCounter(max_steps=5), InitTracker(), RewardSum()))
    policy = GibbsBoltzmannPolicy.from_specs(env.observation_spec, env.action_spec, cells=10,
                                             seed=0)
    plain = GibbsBoltzmannPolicy.from_specs(base.observation_spec, base.action_spec, cells=10,
                                            seed=0)
    assert policy.in_keys == plain.in_keys == ["observation"]
    assert env.rollout(4, policy)["action_cells"].shape == (4, 2)


def test_an_unbounded_entry_names_the_way_to_leave_it_out():
    from torchrl.data import Unbounded
    obs = Composite(observation=OBS, extra=Unbounded(shape=(1,)))
    with pytest.raises(ValueError, match="observation_keys="):
        GibbsBoltzmannPolicy.from_specs(obs, ACT, cells=10)


def test_multicategorical_entries_get_one_cell_per_category():
    obs = Composite(observation=OBS, mode=MultiCategorical([3, 4]))
    policy = GibbsBoltzmannPolicy.from_specs(obs, ACT, cells=10, seed=0)
    assert policy.state_coding.cells.tolist() == [10, 10, 10, 3, 4]


def test_a_string_in_key_names_one_entry_and_out_keys_need_two():
    sc, ac = (GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0).state_coding,
              GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0).action_coding)
    assert GibbsBoltzmannPolicy(sc, ac, in_keys="observation").in_keys == ["observation"]
    with pytest.raises(ValueError, match="two keys"):
        GibbsBoltzmannPolicy(sc, ac, out_keys="ac")


@pytest.mark.parametrize("cls", [GibbsBoltzmannPolicy, QBoltzmannPolicy])
@pytest.mark.parametrize("batch", [(0,), (0, 3), (2, 0)])
def test_an_empty_batch_gets_empty_outputs_with_gradients_on(cls, batch):
    policy = cls.from_specs(OBS, ACT, cells=10, seed=0)
    td = policy(TensorDict({"observation": torch.rand(*batch, 3)}, batch))
    assert td["action"].shape == (*batch, 2) and td["action_cells"].shape == (*batch, 2)
    assert td["action_cells"].dtype == torch.long


def _draws(policy: GibbsBoltzmannPolicy) -> torch.Tensor:
    return policy(TensorDict({"observation": torch.full((4, 3), 0.5)}, [4]))["action_cells"]


def test_a_copy_in_this_process_continues_the_same_stream():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    twin = copy.deepcopy(policy)
    assert torch.equal(_draws(policy), _draws(twin))


def test_in_another_process_the_draws_follow_torchs_global_rng():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    home = _draws(copy.deepcopy(policy))
    moved = copy.deepcopy(policy)
    moved._home = 0  # as if unpickled in a collector's worker
    torch.manual_seed(1)
    first, later = _draws(moved), _draws(moved)
    assert not torch.equal(first, home) and not torch.equal(first, later)
    torch.manual_seed(2)  # a worker seeded differently draws another stream
    other = _draws(moved)
    torch.manual_seed(1)  # seeding again restarts the draws, as for TorchRL's own policies
    assert torch.equal(_draws(moved), first) and not torch.equal(other, first)


def test_manual_seed_in_another_process_makes_it_home():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    draws = []
    for global_seed in (1, 2):
        moved = copy.deepcopy(policy)
        moved._home = 0  # as if unpickled in another process
        torch.manual_seed(global_seed)
        draws.append(_draws(moved.manual_seed(123)))
    at_home = copy.deepcopy(policy).manual_seed(123)
    assert torch.equal(draws[0], draws[1]) and torch.equal(draws[0], _draws(at_home))


def _process_token(_) -> int:
    from rrcc_torch import _rng

    return _rng._PROCESS[0]


def test_a_forked_child_is_another_process_even_where_pids_repeat():
    import multiprocessing as mp

    from rrcc_torch import _rng

    with mp.get_context("fork").Pool(1) as pool:
        child = pool.map(_process_token, [0])[0]
    assert child != _rng._PROCESS[0]


def _target_env() -> TargetEnv:
    return TargetEnv(dim=2)


def _collect(policy: GibbsBoltzmannPolicy) -> TensorDict:
    collector = MultiSyncCollector([_target_env, _target_env], policy, frames_per_batch=8,
                                   total_frames=8, cat_results="stack")
    try:
        collector.set_seed(0)
        return next(iter(collector))
    finally:
        collector.shutdown()


def test_spawned_collector_workers_draw_their_own_reproducible_streams():
    policy = GibbsBoltzmannPolicy.from_specs(TargetEnv(dim=2).observation_spec,
                                             TargetEnv(dim=2).action_spec, cells=10, seed=0)
    first, second = _collect(policy), _collect(policy)
    cells = first["action_cells"]
    assert cells.shape == (2, 4, 2)
    assert not torch.equal(cells[0], cells[1])  # two workers, two streams
    assert torch.equal(cells, second["action_cells"])  # the same on a rerun


def _transition(policy: GibbsBoltzmannPolicy, dtype: torch.dtype = torch.float32) -> TensorDict:
    td = TensorDict({"observation": torch.rand(3, 3, dtype=dtype)}, [3])
    policy(td)
    td["next"] = TensorDict({"observation": torch.rand(3, 3, dtype=dtype),
                             "reward": torch.ones(3, 1, dtype=dtype),
                             "done": torch.zeros(3, 1, dtype=torch.bool),
                             "terminated": torch.zeros(3, 1, dtype=torch.bool)}, [3])
    return td


def test_ngac_loss_forward_runs_in_float64():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    loss = NGACLoss(policy).double()
    out = loss(_transition(policy, torch.float64))
    assert out["loss_critic"].dtype == torch.float64


@pytest.mark.parametrize("cls", [NGACLoss, QLearningLoss])
def test_the_losses_refuse_an_actor_that_is_not_a_boltzmann_policy(cls):
    with pytest.raises(TypeError, match="GibbsBoltzmannPolicy"):
        cls(nn.Linear(2, 2))


def test_the_losses_say_they_take_no_value_estimator():
    loss = NGACLoss(GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0))
    with pytest.raises(NotImplementedError, match="no TorchRL value estimator"):
        loss.make_value_estimator()


@pytest.mark.parametrize("algo", ["ngac", "qlearning"])
def test_an_update_that_diverges_stops_with_a_clear_error(algo):
    if algo == "ngac":
        policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
        loss = NGACLoss(policy)
        loss.critic_weights.data.fill_(float("inf"))
    else:
        policy = QBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
        loss = QLearningLoss(policy)
        td = _transition(policy)
        policy.theta.data.fill_(float("inf"))
    td = _transition(policy) if algo == "ngac" else td
    with pytest.raises(ValueError, match="diverged|NaN"):
        loss.step(td)


def test_a_finite_float64_observation_beyond_float32_acts_like_one_on_the_boxs_edge():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    edge = copy.deepcopy(policy)
    far = policy(TensorDict({"observation": torch.tensor([[1e300, 0.5, 0.5]],
                                                         dtype=torch.float64)}, [1]))
    near = edge(TensorDict({"observation": torch.tensor([[1.0, 0.5, 0.5]])}, [1]))
    assert torch.equal(far["action_cells"], near["action_cells"])
    with pytest.raises(ValueError, match="inf"):
        policy(TensorDict({"observation": torch.tensor([[float("inf"), 0.5, 0.5]],
                                                       dtype=torch.float64)}, [1]))


def test_the_sampler_reads_weights_that_require_grad_and_checks_its_batch():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    v = torch.randn(3, policy.n_action_features, requires_grad=True)
    cells = policy.gibbs.sample(v, torch.ones(3), 2, generator=torch.Generator().manual_seed(0))
    assert cells.shape == (3, 2)
    with pytest.raises(ValueError, match="batch must be an int >= 0"):
        policy.gibbs.uniform_cells(2.5)
