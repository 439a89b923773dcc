"""GibbsBoltzmannPolicy as a TorchRL actor: specs, keys, batches, exploration, collectors."""

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import Binary, Bounded, Composite
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss
from rrcc_torch.toy import TargetEnv

OBS = Composite(joint_angles=Bounded(-1.0, 1.0, shape=(4,)), touch=Binary(n=2, dtype=torch.float32))
ACT = Bounded(torch.tensor([-1.0, 0.0, -2.0]), torch.tensor([1.0, 0.5, 2.0]), shape=(3,))


def _obs(*batch, seed=0):
    gen = torch.Generator().manual_seed(seed)
    return TensorDict(
        {"joint_angles": torch.rand(*batch, 4, generator=gen) * 2 - 1,
         "touch": (torch.rand(*batch, 2, generator=gen) > 0.5).float()}, batch)


def test_from_specs_concatenates_composite_entries_with_binary_dims_on_two_cells():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    assert policy.in_keys == ["joint_angles", "touch"]
    assert policy.out_keys == ["action", "action_cells", "state_features", "action_features"]
    assert policy.state_coding.cells.tolist() == [10, 10, 10, 10, 2, 2]
    assert policy.theta.shape == (400, 400)
    assert policy.sweeps == 15  # 5 x action dimension


@pytest.mark.parametrize("batch", [(), (5,), (2, 3)])
def test_actions_are_cell_centres_inside_the_action_bounds(batch):
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    td = policy(_obs(*batch))
    action, cells = td["action"], td["action_cells"]
    assert action.shape == (*batch, 3) and cells.shape == (*batch, 3)
    assert cells.dtype == torch.long
    assert ACT.is_in(action.reshape(-1, 3)[0])
    width = (ACT.space.high - ACT.space.low) / 10
    assert torch.allclose(action, ACT.space.low + (cells + 0.5) * width)


def test_seeded_policies_repeat_their_actions_exactly():
    a = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=3)
    b = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=3)
    with torch.no_grad():
        a.theta.normal_(generator=torch.Generator().manual_seed(0))
        b.theta.copy_(a.theta)
    for step in range(5):
        obs = _obs(4, seed=step)
        assert torch.equal(a(obs.clone())["action_cells"], b(obs.clone())["action_cells"])


def test_deterministic_mode_returns_the_coordinate_ascent_maximiser():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, Bounded(-1.0, 1.0, shape=(2,)), cells=8, seed=0)
    with torch.no_grad():
        policy.theta.normal_(generator=torch.Generator().manual_seed(0)).mul_(50)
    obs = _obs(16)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        first = policy(obs.clone())["action_cells"]
        second = policy(obs.clone())["action_cells"]
    assert torch.equal(first, second)
    v, _ = policy.energy_weights(policy.state_indices(obs))
    exact = policy.gibbs.exact_mode(v)
    assert torch.allclose(policy.gibbs.energy(v, first), policy.gibbs.energy(v, exact), atol=1e-5)
    with set_exploration_type(ExplorationType.RANDOM):
        sampled = torch.stack([policy(obs.clone())["action_cells"] for _ in range(5)])
    assert not (sampled == first).all()


def test_exact_sampler_option_draws_from_the_flat_distribution():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, Bounded(-1.0, 1.0, shape=(2,)), cells=5, seed=0,
                                             sampler="exact")
    with torch.no_grad():
        policy.theta.normal_(generator=torch.Generator().manual_seed(0)).mul_(20)
    obs = _obs().expand(4000).clone()
    cells = policy(obs)["action_cells"]
    v, _ = policy.energy_weights(policy.state_indices(obs[:1]))
    exact = policy.gibbs.exact_probs(v, torch.ones(1))[0]
    counts = torch.bincount(cells[:, 0] * 5 + cells[:, 1], minlength=25).float() / 4000
    assert 0.5 * (counts - exact).abs().sum() < 0.05


def test_state_dict_round_trip_restores_codings_and_sampler_tables():
    a = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=1)
    b = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=2)
    with torch.no_grad():
        a.theta.normal_(generator=torch.Generator().manual_seed(0)).mul_(10)
    b.load_state_dict(a.state_dict())
    obs = _obs(8)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(a(obs.clone())["action_cells"], b(obs.clone())["action_cells"])
    assert torch.equal(a.gibbs.outside_table, b.gibbs.outside_table)


def test_bad_observations_raise_value_errors():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    obs = _obs(2)
    obs["joint_angles"][0, 0] = float("nan")
    with pytest.raises(ValueError, match="NaN"):
        policy(obs)
    with pytest.raises(KeyError, match="touch"):
        policy(TensorDict({"joint_angles": torch.zeros(4)}, []))
    with pytest.raises(ValueError, match="discrete actions are not supported"):
        GibbsBoltzmannPolicy.from_specs(OBS, Binary(n=2), cells=10)
    with pytest.raises(ValueError, match="unknown sampler"):
        GibbsBoltzmannPolicy.from_specs(OBS, ACT, sampler="metropolis")


def test_policy_and_loss_drop_into_a_torchrl_collector():
    env = TargetEnv(dim=2, seed=0)
    policy = GibbsBoltzmannPolicy.from_specs(env.observation_spec, env.action_spec, cells=10,
                                             seed=0)
    loss = NGACLoss(policy)
    optim = loss.make_optimizer(alpha_p=0.01)
    collector = Collector(env, policy, frames_per_batch=16, total_frames=64,
                          auto_register_policy_transforms=False)
    batches = 0
    for batch in collector:
        assert batch["action_cells"].shape == (16, 2)
        assert env.action_spec.is_in(batch["action"][0])
        out = loss(batch)
        optim.zero_grad()
        sum(out[k] for k in out.keys() if k.startswith("loss_")).backward()
        optim.step()
        batches += 1
    collector.shutdown()
    assert batches == 4
    assert policy.theta.abs().sum() > 0  # the actor moved


def test_from_specs_skips_info_entries_and_accepts_explicit_keys():
    from torchrl.data import Unbounded

    spec = OBS.clone()
    spec["info"] = Composite(substeps=Unbounded(shape=(1,), dtype=torch.int64),
                             touch_event=Binary(n=1, dtype=torch.bool))
    policy = GibbsBoltzmannPolicy.from_specs(spec, ACT, cells=10, seed=0)
    assert policy.in_keys == ["joint_angles", "touch"]
    only_angles = GibbsBoltzmannPolicy.from_specs(spec, ACT, cells=10, seed=0,
                                                  observation_keys=["joint_angles"])
    assert only_angles.in_keys == ["joint_angles"]
    with pytest.raises(ValueError, match="Unbounded"):
        GibbsBoltzmannPolicy.from_specs(spec, ACT, observation_keys=[("info", "substeps")])


@pytest.mark.parametrize("dims, cells", [(3, 5), (4, 4)])
def test_greedy_actions_are_the_exact_maximiser_on_grids_small_enough_to_enumerate(dims, cells):
    def policy(exact_mode_cells):
        p = GibbsBoltzmannPolicy.from_specs(
            Bounded(0.0, 1.0, shape=(2,)), Bounded(-1.0, 1.0, shape=(dims,)), cells=cells,
            n_state_features=50, n_action_features=50, seed=0,
            exact_mode_cells=exact_mode_cells)
        with torch.no_grad():
            p.theta.copy_(torch.randn(p.theta.shape, generator=torch.Generator().manual_seed(1)))
        return p

    td = TensorDict({"observation": torch.rand(300, 2, generator=torch.Generator()
                                               .manual_seed(2))}, [300])
    exact = policy(cells**dims)  # the grid is enumerated: the exact maximiser
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        chosen = exact(td.clone())["action_cells"]
    v, _ = exact.energy_weights(exact.state_coding(td["observation"]))
    assert torch.equal(chosen, exact.gibbs.exact_mode(v))
    ascent = policy(0)  # never enumerate: the best coordinate-ascent maximiser, as before
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        ascended = ascent(td.clone())["action_cells"]
    starts = ascent.mode_starts.expand(300, -1, -1)
    assert torch.equal(ascended, ascent.gibbs.ascend(v, starts)[0])


def test_every_entry_the_policy_writes_lies_in_its_output_spec():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0)
    td = policy(_obs(5))
    spec = policy.output_spec
    assert sorted(spec.keys()) == sorted(policy.out_keys)
    for row in range(5):
        assert spec.is_in(td[row].select(*policy.out_keys))


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_epsilon_mixes_uniform_cells_into_samples_but_not_into_greedy_or_own_draws(backend):
    """With ``epsilon`` a sampled row is a uniformly random cell with that probability (its
    action and features those of the cell); the Boltzmann draws before the mixing, greedy
    actions and ``explore=False`` draws are those of the same policy without it."""
    kwargs = {"cells": 10, "seed": 3, "backend": backend, "theta_init": 0.0}
    plain = GibbsBoltzmannPolicy.from_specs(OBS, ACT, **kwargs)
    mixed = GibbsBoltzmannPolicy.from_specs(OBS, ACT, epsilon=0.3, **kwargs)
    with torch.no_grad():  # a peaked policy, so that uniform cells stand out
        plain.theta.normal_(0.0, 30.0, generator=torch.Generator().manual_seed(1))
        mixed.theta.copy_(plain.theta)
    obs = torch.cat([_obs(4000)["joint_angles"], _obs(4000)["touch"]], -1)
    cells, action, s_idx, a_idx = mixed.choose(obs)
    ref_cells, *_ = plain.choose(obs)
    picked = (cells != ref_cells).any(-1)
    assert 0.25 < picked.float().mean() < 0.32  # 0.3, less the uniform cells that coincide
    assert torch.equal(action, mixed.action_coding.cell_centres(cells))
    assert torch.equal(a_idx, mixed.action_coding.indices_from_cells(cells))
    for axis, n in enumerate(mixed.action_coding.cells.tolist()):  # the picked rows: uniform
        counts = torch.bincount(cells[picked, axis], minlength=n).float()
        assert counts.min() > 0.5 * counts.mean()
    for p in (plain, mixed):
        p.generator.manual_seed(7)
    assert torch.equal(mixed.choose(obs, explore=False)[0], plain.choose(obs)[0])
    assert torch.equal(mixed.choose(obs, greedy=True)[0], plain.choose(obs, greedy=True)[0])
    with pytest.raises(ValueError, match="epsilon must be a finite number >= 0 and <= 1"):
        GibbsBoltzmannPolicy.from_specs(OBS, ACT, epsilon=1.5, **kwargs)


def test_uniform_on_repeat_mixes_uniform_cells_only_where_the_coded_state_repeats():
    """A batch sampled twice in the same states gets uniform cells the second time; one row
    whose state changed keeps the policy's draw."""
    kwargs = {"cells": 10, "seed": 3, "theta_init": 0.0}
    plain = GibbsBoltzmannPolicy.from_specs(OBS, ACT, **kwargs)
    mixed = GibbsBoltzmannPolicy.from_specs(OBS, ACT, uniform_on_repeat=True, **kwargs)
    with torch.no_grad():  # a peaked policy: its draws sit on few cells
        plain.theta.normal_(0.0, 30.0, generator=torch.Generator().manual_seed(1))
        mixed.theta.copy_(plain.theta)
    obs = torch.cat([_obs(2000)["joint_angles"], _obs(2000)["touch"]], -1)
    first, *_ = mixed.choose(obs)
    assert torch.equal(first, plain.choose(obs)[0])  # nothing to repeat yet
    moved = obs.clone()
    moved[0] = torch.tensor([0.9, -0.9, 0.9, -0.9, 1.0, 0.0])  # row 0 in another state
    plain.generator.set_state(mixed.generator.get_state())
    second, action, _, a_idx = mixed.choose(moved)
    ref, *_ = plain.choose(moved)
    changed = (second != ref).any(-1)
    assert not changed[0] and changed[1:].float().mean() > 0.9  # uniform where repeated
    assert torch.equal(action, mixed.action_coding.cell_centres(second))
    assert torch.equal(a_idx, mixed.action_coding.indices_from_cells(second))


def test_uniform_on_repeat_k_waits_for_k_repeats_in_a_row_and_a_new_state_restarts_the_count():
    """With k = 3 the first three samples in one state are the policy's (runs of 0, 1 and 2
    repeats), the fourth, the third repeat, is uniform; a row that moves starts counting
    again; the memory round-trips through ``repeats``."""
    kwargs = {"cells": 10, "seed": 3, "theta_init": 0.0}
    plain = GibbsBoltzmannPolicy.from_specs(OBS, ACT, **kwargs)
    mixed = GibbsBoltzmannPolicy.from_specs(OBS, ACT, uniform_on_repeat=3, **kwargs)
    with torch.no_grad():  # a peaked policy: a uniform cell differs from its draw
        plain.theta.normal_(0.0, 30.0, generator=torch.Generator().manual_seed(1))
        mixed.theta.copy_(plain.theta)
    obs = torch.cat([_obs(500)["joint_angles"], _obs(500)["touch"]], -1)
    moved = obs.clone()
    moved[0] = torch.tensor([0.9, -0.9, 0.9, -0.9, 1.0, 0.0])

    def sample(x):
        plain.generator.set_state(mixed.generator.get_state())
        ref, *_ = plain.choose(x)
        return (mixed.choose(x)[0] != ref).any(-1)

    for _ in range(3):  # run lengths 0, 1, 2: below k
        assert not sample(obs).any()
    saved = mixed.repeats
    assert torch.equal(saved["run"], torch.full((500,), 2))
    changed = sample(moved)  # run 3 where the state stayed, 0 in row 0
    assert not changed[0] and changed[1:].float().mean() > 0.9
    mixed.repeats = saved  # back to the memory before that sample: the same picks again
    assert torch.equal(sample(moved), changed)
    mixed.repeats = None  # forgotten: nothing repeats
    assert not sample(obs).any()
    with pytest.raises(ValueError, match="uniform_on_repeat must be an int >= 0"):
        GibbsBoltzmannPolicy.from_specs(OBS, ACT, uniform_on_repeat=-1, **kwargs)


def test_repeat_of_observation_waits_for_the_observation_itself_to_repeat():
    """Judged on the observation, a change too small to move the coding still counts as a
    move; the same observation again gets a uniform cell; without ``obs`` it is an error."""
    kwargs = {"cells": 10, "seed": 3, "theta_init": 0.0, "uniform_on_repeat": 1}
    by_coding = GibbsBoltzmannPolicy.from_specs(OBS, ACT, **kwargs)
    by_obs = GibbsBoltzmannPolicy.from_specs(OBS, ACT, repeat_of="observation", **kwargs)
    with torch.no_grad():
        by_coding.theta.normal_(0.0, 30.0, generator=torch.Generator().manual_seed(1))
        by_obs.theta.copy_(by_coding.theta)
    obs = torch.cat([_obs(500)["joint_angles"], _obs(500)["touch"]], -1)
    nudged = obs.clone()
    nudged[:, 0] += 1e-6  # the same rectangles, another observation
    for policy in (by_coding, by_obs):
        policy.choose(obs)
    state_idx = by_obs.state_coding(nudged)
    assert torch.equal(state_idx, by_obs.state_coding(obs))
    by_coding.generator.set_state(by_obs.generator.get_state())
    plain, *_ = by_coding.choose(nudged, explore=False)
    by_coding.generator.set_state(by_obs.generator.get_state())
    assert torch.equal(by_obs.choose(nudged, state_idx)[0], plain)  # moved: the policy's
    assert (by_coding.choose(nudged)[0] != plain).any(-1).float().mean() > 0.9  # coding: same
    by_obs.choose(nudged, state_idx)  # the same observation again: a run of 1
    assert by_obs.repeats["run"].eq(1).all() and by_obs.repeats["state"].dtype == obs.dtype
    with pytest.raises(ValueError, match="pass obs to choose"):
        by_obs.choose(None, state_idx)
    assert torch.equal(by_obs.choose(None, state_idx, greedy=True)[0],
                       by_obs.choose(nudged, greedy=True)[0])  # greedy needs no observation
    with pytest.raises(ValueError, match="unknown repeat_of 'obs'"):
        GibbsBoltzmannPolicy.from_specs(OBS, ACT, repeat_of="obs", **kwargs)


def test_observations_compared_for_repeats_are_checked_and_so_is_a_restored_memory():
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=3, uniform_on_repeat=1,
                                             repeat_of="observation")
    obs = torch.cat([_obs(5)["joint_angles"], _obs(5)["touch"]], -1)
    state_idx = policy.state_coding(obs)
    with pytest.raises(ValueError, match=r"obs must have shape \[\*batch, 6\]"):
        policy.choose(obs[:, :5], state_idx)
    bad = obs.clone()
    bad[0, 0] = float("nan")
    with pytest.raises(ValueError, match="obs contains NaN"):
        policy.choose(bad, state_idx)
    with pytest.raises(ValueError, match="one observation per coded state"):
        policy.choose(obs[:1], state_idx)
    policy.choose(obs, state_idx)
    memory = policy.repeats
    for wrong in ({"state": memory["state"]}, {"state": memory["state"][:, :5],
                                              "run": memory["run"]},
                  {"state": memory["state"], "run": -memory["run"] - 1}, "memory"):
        with pytest.raises(ValueError, match=r"repeats must be None or a dict"):
            policy.repeats = wrong
    policy.repeats = memory
    assert torch.equal(policy.repeats["state"], obs)


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_noise_hold_k_reuses_a_samples_draws_for_k_samples_then_draws_anew(backend):
    """With k = 3 the first sample is the unheld policy's (the same numbers from the same
    generator), the next two reuse its draws without touching the generator, so in unchanged
    states they repeat its cells; the fourth draws anew. A draw with ``explore=False`` and a
    greedy action neither use nor move the hold; ``held`` round-trips the hold."""
    kwargs = {"cells": 10, "seed": 3, "backend": backend}
    plain = GibbsBoltzmannPolicy.from_specs(OBS, ACT, **kwargs)
    held = GibbsBoltzmannPolicy.from_specs(OBS, ACT, noise_hold=3, **kwargs)
    with torch.no_grad():
        plain.theta.normal_(0.0, 3.0, generator=torch.Generator().manual_seed(1))
        held.theta.copy_(plain.theta)
    obs = torch.cat([_obs(400)["joint_angles"], _obs(400)["touch"]], -1)
    first, *_ = held.choose(obs)
    assert torch.equal(first, plain.choose(obs)[0])
    after_first = held.generator.get_state()
    own, *_ = held.choose(obs, explore=False)  # a draw of its own: drawn anew
    assert torch.equal(own, plain.choose(obs)[0]) and not torch.equal(own, first)
    held.choose(obs, greedy=True)
    held.generator.set_state(after_first)
    saved = held.held
    assert saved["used"] == 1
    second, *_ = held.choose(obs)
    assert torch.equal(second, first) and torch.equal(held.generator.get_state(), after_first)
    assert torch.equal(held.choose(obs)[0], first)  # the third: still held
    fourth, *_ = held.choose(obs)
    assert (fourth != first).any(-1).float().mean() > 0.5  # a new draw
    held.held = saved  # back to the hold after the first sample
    held.generator.set_state(after_first)
    assert torch.equal(held.choose(obs)[0], first)
    other = obs.clone()
    other[:, :4] = -other[:, :4]  # other states: the held draws, another policy's row
    assert not torch.equal(held.choose(other)[0], first)
    held.held = None  # a new hold starts with a new draw
    assert not torch.equal(held.choose(obs)[0], first)


def test_noise_hold_is_checked_and_so_is_a_restored_hold():
    for bad in (0, -2, 1.5):
        with pytest.raises(ValueError, match="noise_hold must be an int >= 1"):
            GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, noise_hold=bad)
    for other in ({"warm_start": True}, {"sampler": "exact"}):
        with pytest.raises(ValueError, match="noise_hold > 1 holds the draws of a Gibbs chain"):
            GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, noise_hold=2, **other)
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0, noise_hold=4)
    assert policy.held is None
    policy.choose(torch.zeros(5, 6))
    saved = policy.held
    for wrong in ({"u_start": saved["u_start"], "noise": saved["noise"]},
                  {**saved, "used": 5}, {**saved, "u_start": saved["u_start"][:, :2]},
                  {**saved, "noise": saved["noise"][:, :, :4]},
                  {**saved, "noise": saved["noise"].double()}, "held"):
        with pytest.raises(ValueError, match=r"held must be None or a dict"):
            policy.held = wrong
    bad_u = saved["u_start"].clone()
    bad_u[0, 0] = 1.5
    nan_noise = saved["noise"].clone()
    nan_noise[0, 0, 0, 0] = float("nan")
    for wrong in ({**saved, "u_start": bad_u}, {**saved, "noise": nan_noise},
                  {**saved, "used": True}):
        with pytest.raises(ValueError, match=r"held must be None or a dict"):
            policy.held = wrong
    policy.held = {**saved, "used": np.int64(1)}
    assert policy.held["used"] == 1 and type(policy.held["used"]) is int
    policy.held = saved
    assert torch.equal(policy.held["noise"], saved["noise"])
    policy.warm_start = True  # set after construction: refused at the next sample
    with pytest.raises(ValueError, match="noise_hold > 1 holds the draws of a Gibbs chain"):
        policy.choose(torch.zeros(5, 6))
    policy.warm_start = False
    policy.sampler = "exact"
    with pytest.raises(ValueError, match="noise_hold > 1 holds the draws of a Gibbs chain"):
        policy.choose(torch.zeros(5, 6))


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_a_hold_made_before_sweeps_changed_is_drawn_anew(backend):
    policy = GibbsBoltzmannPolicy.from_specs(OBS, ACT, cells=10, seed=0, noise_hold=4,
                                             backend=backend)
    policy.choose(torch.zeros(5, 6))
    before = policy.generator.get_state()
    policy.sweeps = 40
    policy.choose(torch.zeros(5, 6))
    assert policy.held["noise"].shape[0] == 40 and policy.held["used"] == 1
    assert not torch.equal(policy.generator.get_state(), before)
