"""The online loop: the env stepped directly, one update per transition, one action per state.

Each step of :class:`OnlineLoop` chooses ``N`` actions (one per sub-env), steps the env
(``step_and_maybe_reset``, all of its ``N`` sub-envs at once), codes the ``N`` next states and
updates the learner on the ``N`` transitions one after another in batch order (``N`` online
learners sharing the weights; with ``N = 1``, the paper's one update per decision step). The
next step acts from the coded next states where no episode restarted, and the update reads the
features the policy coded when it acted, so a state is coded once.

For the paper's NGAC and Q-learning on the compiled backend (no ``optimizer``), everything
after the env step is one compiled call (``backend.online_step``): code the next states,
update on the ``N`` transitions, choose the next step's actions from the states just coded
(or from the reset states where an episode restarted); for ``NGACLambdaLoss`` too, with its
own draw of ``a'`` and the uniform actions mixed into the next ones (``NGACLambdaStep``; a
step whose next actions act on reset states goes step by step), past the checks and
tensordicts of ``policy.choose`` and ``loss.update``.
Its draws are the step-by-step path's, in the same order, so both give the same run to the
bit; the next actions are drawn at the end of a step rather than at the start of the next,
which :meth:`OnlineLoop.step`'s
``act_next`` controls (the trainer passes False before each checkpoint and each
``on_window`` call). One plain gymnasium env under TorchRL's ``GymEnv`` (batch size ``[]``, no
transforms, frame skip or info readers), gymnasium's synchronous vector env as the gymnasium
tasks wrap it (``N`` envs, same-step autoreset, no transform beyond TorchRL's own), one of
this library's PyBullet envs as built (the crawler, the arm, the batch of arms), or a
``SerialEnv`` of such envs (the tasks' ``N`` crawlers), is then stepped directly,
without the tensordicts of ``step_and_maybe_reset``: the same observations (in the spec's
dtype), rewards (rounded to float32), done flags and resets, so again the same run to the bit,
without the wrapper's cost per step (for every learner without an ``optimizer``).

With ``N = 1`` a run is the run TorchRL's one-frame ``Collector`` gives, to the bit: that
collector runs the policy once on the first state while it sets up, and a fresh loop draws that
action too (and drops it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from rrcc_torch import GibbsBoltzmannPolicy, NGACLambdaLoss, NGACLoss, QLearningLoss
from rrcc_torch._td_loss import Transition
from rrcc_torch.backend import _observation_numpy
from rrcc_torch.checks import as_real

__all__ = ["OnlineLoop"]


class OnlineLoop:
    """Online training on ``env``: :meth:`step` takes one step of every sub-env and learns.

    Args:
        env: a TorchRL env with batch size ``[]`` or ``[N]`` (``SerialEnv``, a vectorised
            ``GymWrapper``, ``ArmBatchEnv``, ...), whose observation entries are the policy's
            ``in_keys``.
        policy: the actor: its ``choose`` acts on a flat batch.
        loss: the learner (``NGACLoss``, ``NGACLambdaLoss`` or ``QLearningLoss``) on
            ``policy``.
        alpha_p: the actor's step ``α_p`` (NGAC's :meth:`~rrcc_torch.NGACLoss.update`).
        optimizer: None, or a torch optimizer over ``loss``'s parameters: each step then
            takes one optimizer step on the summed ``loss_*`` of the ``N`` transitions (their
            mean) instead of the in-place updates.

    Attributes:
        transition: the last step's ``N`` transitions as the update read them (coded states
            and actions, rewards, bootstrap flags); None before the first step and with an
            ``optimizer``.
        diagnostics: what that update returned per transition: ``(δ, Â, V(s))`` ``[N, 3]``
            for NGAC, ``(y - Q(s, a), Q(s, a))`` ``[N, 2]`` for Q-learning.
        ended: which of those transitions ended their episode (terminated or truncated; the
            env restarted there), ``[N]`` bool.

    Example:
        >>> from rrcc_torch.trainers import OnlineLoop, get_task, make_agent
        >>> task = get_task("target-2")
        >>> env = task.env(seed=0)
        >>> policy, loss = make_agent(task, "ngac", env, seed=0)
        >>> loop = OnlineLoop(env, policy, loss, alpha_p=0.001)
        >>> loop.start()
        >>> reward, td_error, cells = loop.step()
        >>> cells.shape, loop.diagnostics.shape
        (torch.Size([1, 2]), torch.Size([1, 3]))
    """

    def __init__(self, env: EnvBase, policy: GibbsBoltzmannPolicy,
                 loss: NGACLoss | NGACLambdaLoss | QLearningLoss, alpha_p: float,
                 optimizer: torch.optim.Optimizer | None = None):
        self.env, self.policy, self.loss = env, policy, loss
        self._ngac = isinstance(loss, NGACLoss | NGACLambdaLoss)  # they take alpha_p
        if self._ngac:  # checked here once: the compiled step takes it as it is
            alpha_p = as_real(alpha_p, "alpha_p", at_least=0.0)
        self.alpha_p, self.optimizer = float(alpha_p), optimizer
        self.num_envs = max(1, env.batch_size.numel())
        keys = loss.tensor_keys
        self._reward_key = keys.reward
        self._ended_key = keys.terminated if keys.terminated in env.full_done_spec.keys(
            True, True) else keys.done
        # one compiled call per step where the backend has one for this learner
        self._fused = None if optimizer is not None else policy.backend.online_step(policy,
                                                                                     loss)
        self._td: TensorDictBase | None = None  # the root: the states the next step acts from
        self._next_idx: torch.Tensor | None = None  # those states coded, if they are
        self._chosen: tuple[torch.Tensor, ...] = ()  # cells, state and action features
        self._pending = False  # the root holds the actions _chosen (drawn by the last step)
        self._action: torch.Tensor | None = None  # the actions _chosen, as written
        # a plain gymnasium env under TorchRL's GymEnv or one of this library's PyBullet envs,
        # stepped directly (the same numbers)
        self._direct = (_direct_stepper(env, policy) if optimizer is None and (
            self._reward_key, self._ended_key) == ("reward", "terminated") else None)
        self._direct_obs: np.ndarray | None = None  # its observation the root lacks yet
        self._transition: Transition | None = None  # the last step's N transitions (coded)
        self._raw: tuple | None = None  # or its parts, read into one on first access
        self.diagnostics: torch.Tensor | None = None  # its update's per-transition terms
        self.ended: torch.Tensor | None = None  # whose episode ended there (done flags)

    @property
    def transition(self) -> Transition | None:
        """The last step's ``N`` transitions as the update read them (None before the first
        step and with an ``optimizer``)."""
        if self._raw is not None:
            state_idx, action_idx, cells, next_idx, reward, terminated = self._raw
            self._transition = Transition(
                state_idx=state_idx, action_idx=action_idx, action_cells=cells,
                next_state_idx=next_idx,
                reward=torch.from_numpy(reward.astype(np.float32)),
                bootstrap=torch.from_numpy(np.float32(1.0) - terminated.astype(np.float32)))
            self._raw = None
        return self._transition

    def _obs(self, td: TensorDictBase) -> torch.Tensor:
        """The policy's flat observations ``[N, d_s]`` in ``td``."""
        return self.policy.observation(td).reshape(self.num_envs, -1)

    def _act(self, td: TensorDictBase, state_idx: torch.Tensor | None = None) -> None:
        """Choose the actions for the states in ``td`` and write them there."""
        policy = self.policy
        with torch.no_grad():  # as in a collector's rollout: the compiled kernels act
            obs = (self._obs(td) if state_idx is None or policy.needs_observation
                   else None)
            cells, action, state_idx, action_idx = policy.choose(obs, state_idx)
        shape = td.batch_size
        self._write(td, cells, action)
        if self.optimizer is not None:  # the loss's forward reads the features from the batch
            for key, idx in zip(policy.feature_keys, (state_idx, action_idx), strict=True):
                td.set(key, idx.reshape(*shape, -1))
        self._chosen = (cells, state_idx, action_idx)
        self._td = td

    def _write(self, td: TensorDictBase, cells: torch.Tensor, action: torch.Tensor) -> None:
        """Write the actions and their cells into ``td`` (the root the env steps next)."""
        shape = td.batch_size
        td.set(self.policy.out_keys[0], action.reshape(*shape, -1))
        td.set(self.policy.out_keys[1], cells.reshape(*shape, -1))
        self._action = action

    def start(self, replay: torch.Tensor | None = None) -> None:
        """Reset the env (a fresh run) or drive it back to where a run stopped (a resume).

        Args:
            replay: None for a fresh run; else the action cells taken so far, ``[T·N, D]`` in
                transition order (env step major, sub-env minor), driven into the freshly
                reset env to reach the state the run stopped in (the caller then restores
                the RNG states before the first :meth:`step`).
        """
        td = self.env.reset()
        self._next_idx, self._pending, self._direct_obs = None, False, None
        if replay is None:
            self._act(td)  # as the collector's set-up did: that action is dropped
            return
        policy, shape = self.policy, td.batch_size
        for row in replay.long().reshape(-1, self.num_envs, policy.action_dim):
            action = policy.action_coding.cell_centres(row, check=False)
            if policy.action_dtype is not None:
                action = action.to(policy.action_dtype)
            td.set(policy.out_keys[0], action.reshape(*shape, -1))
            _, td = self.env.step_and_maybe_reset(td)
        self._td = td

    def step(self, act_next: bool = True) -> tuple[float, float, torch.Tensor]:
        """The actions, one step of every sub-env, the update on its ``N`` transitions.

        Where the backend fuses the learner's step (the paper's NGAC, Q-learning and
        ``NGACLambdaLoss`` on the compiled backend, no ``optimizer``), coding the next states,
        the update and the next actions are one call, so the next step's actions are drawn at
        the end of this one (``act_next``), after the update, as the step-by-step order draws
        them. The run is the step-by-step run to the bit as long as nothing else draws from
        the policy's generator (away from home: torch's global one) between steps, and the
        policy's settings (``sweeps``, ``warm_start``, ...) stay as they are: a setting
        changed between steps applies from the next action drawn, one step later than step by
        step.

        Args:
            act_next: draw the next step's actions now, where the step is fused. Pass False
                before anything between steps that draws from the policy's generator, reads
                or saves its state (a checkpoint, an evaluation that samples) or changes the
                policy's settings: the next step then draws them first, and the generator is
                where the step-by-step loop leaves it. Defaults to ``True``.

        Returns:
            ``(reward, td_error, cells)``: the sum of the ``N`` rewards, the sum of the ``N``
                TD errors (each rounded to float32, as the losses report them) and the cells
                taken ``[N, D]`` (long).

        Raises:
            ValueError: if an update diverged (a TD error is NaN or inf), or a next state holds
                NaN or inf (a reset state: when the step draws the actions for it).
        """
        if self._direct is not None:
            return self._direct_step(act_next)
        if not self._pending:
            self._act(self._td, self._next_idx)
        cells = self._chosen[0]
        full, root = self.env.step_and_maybe_reset(self._td)
        self._pending = False
        nxt = full.get("next")
        n = self.num_envs
        reward = nxt.get(self._reward_key).reshape(n)
        if self.optimizer is not None:
            out = self.loss(full)
            self.optimizer.zero_grad()
            sum(v for k, v in out.items() if k.startswith("loss_")).backward()
            self.optimizer.step()
            td_sum = float(out["td_error"]) * n
            self._td, self._next_idx = root, None
            return float(reward.sum()), td_sum, cells
        ended = nxt.get("done").reshape(n)
        terminated = nxt.get(self._ended_key).reshape(n)
        restarted = bool(ended.any())
        if self._fused is not None:
            act_obs = None
            if restarted and act_next:  # the next actions act on the reset observations
                act_obs = _numpy_obs(self._obs(root))
            real = reward.dtype in (torch.float32, torch.float64)
            read = (reward if real else reward.to(torch.float32)).numpy()  # as losses read it
            next_obs = _observation_numpy(self.policy, nxt)  # a view, where one entry holds it
            out = self._fused_update(
                _numpy_obs(self._obs(nxt)) if next_obs is None else next_obs, read,
                terminated.numpy(), ended, restarted, act_obs, act_next)
            if out is not None:
                self._td = root
                if self._pending:
                    self._write(root, self._chosen[0], self._action)
                return (float(read[0]) if n == 1 and real else float(reward.sum())), out, cells
        td_sum = self._update(self._obs(nxt), reward, terminated, ended, restarted)
        self._td = root  # where no episode restarted, it holds the next states just coded
        return float(reward.sum()), td_sum, cells

    def _update(self, next_obs: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor,
                ended: torch.Tensor, restarted: bool) -> float:
        """The learner's own update on the step's transitions (step by step); the sum of
        their TD errors, each rounded to float32."""
        cells, state_idx, action_idx = self._chosen
        next_idx = self.policy.state_coding(next_obs)
        tr = Transition(state_idx=state_idx, action_idx=action_idx, action_cells=cells,
                        next_state_idx=next_idx, reward=reward.to(torch.float32),
                        bootstrap=1.0 - terminated.to(torch.float32))
        if self._ngac:
            diag = self.loss.update(tr, self.alpha_p, sequential=True, ended=ended)
        else:
            diag = self.loss.update(tr, sequential=True)
        self._transition, self._raw, self.diagnostics, self.ended = tr, None, diag, ended
        self._next_idx = None if restarted else next_idx
        return float(diag[:, 0].to(torch.float32).double().sum())

    def _fused_update(self, next_obs: np.ndarray, reward: np.ndarray, terminated: np.ndarray,
                      ended: torch.Tensor, restarted: bool, act_obs: np.ndarray | None,
                      act_next: bool) -> float | None:
        """The update and (with ``act_next``) the next actions in one compiled call
        (``backend.online_step``); the sum of the TD errors as :meth:`_update` gives it, or
        None, nothing done, where the compiled step does not serve now."""
        cells, state_idx, action_idx = self._chosen
        out = self._fused(state_idx.numpy(), action_idx.numpy(), cells, next_obs, reward,
                          terminated, act_obs, act_next, self.alpha_p, ended.numpy())
        if out is None:
            return None
        next_idx, diag, chosen = out
        self._raw = (state_idx, action_idx, cells, next_idx, reward, terminated)
        self._transition, self.diagnostics, self.ended = None, diag, ended
        if chosen is None:
            self._next_idx = None if restarted else next_idx
        else:
            self._chosen, self._action = (chosen[0], chosen[2], chosen[3]), chosen[1]
            self._pending = True
        if diag.shape[0] == 1:  # one value: the sum below without its tensor ops
            return float(np.float32(diag.numpy()[0, 0]))
        return float(diag[:, 0].to(torch.float32).double().sum())

    def _direct_step(self, act_next: bool) -> tuple[float, float, torch.Tensor]:
        """:meth:`step` on an env stepped directly, without TorchRL's tensordicts."""
        direct = self._direct
        if not self._pending:
            if self._direct_obs is not None:  # the root learns the observations it acts on
                direct.write(self._td, self._direct_obs)
                self._direct_obs = None
            self._act(self._td, self._next_idx)
        self._pending = False
        cells = self._chosen[0]
        next_obs, reward, terminated, ended = direct.step(self._action)
        restarted = bool(ended.any())
        act_obs = direct.reset() if restarted else None
        self._direct_obs = act_obs if restarted else next_obs
        ended = torch.from_numpy(ended)
        td_sum = None
        if self._fused is not None:
            td_sum = self._fused_update(next_obs, reward, terminated, ended, restarted,
                                        act_obs if act_next else None, act_next)
        if td_sum is None:
            td_sum = self._update(torch.from_numpy(next_obs), torch.from_numpy(reward),
                                  torch.from_numpy(terminated), ended, restarted)
        # the sum as TorchRL's path takes it (torch's, in float32, for more than one env)
        total = float(reward[0]) if reward.shape[0] == 1 else float(torch.from_numpy(reward).sum())
        return total, td_sum, cells


class _DirectGym:
    """The gymnasium env inside a plain TorchRL ``GymEnv`` (one env, no frame skip, no info
    readers, one ``Box`` observation, NumPy actions), stepped directly: the numbers
    ``step_and_maybe_reset`` gives (the observation in its spec's dtype, the reward rounded to
    float32, done = terminated or truncated, a reset when an episode ends), without its
    tensordicts."""

    def __init__(self, env: Any, obs_key: str, obs_dtype: np.dtype, shape: torch.Size):
        self.env, self.obs_dtype = env, obs_dtype
        self.keys, self.shapes = [obs_key], [shape]  # the entries it writes, as _DirectBullet

    @classmethod
    def of(cls, env: EnvBase, policy: GibbsBoltzmannPolicy) -> _DirectGym | None:
        """The direct stepper of ``env``, or None where it is not such a plain ``GymEnv``."""
        try:
            from torchrl.envs import GymEnv
        except ImportError:  # pragma: no cover - torchrl always has it
            return None
        import gymnasium

        keys = list(env.observation_spec.keys(True, True)) if type(env) is GymEnv else []
        if not (keys == ["observation"] and policy.in_keys == keys and _plain(env)
                and isinstance(getattr(env._env, "observation_space", None),
                               gymnasium.spaces.Box)
                and getattr(env, "_convert_actions_to_numpy", False)
                and env.wrapper_frame_skip == 1 and not env.info_dict_reader
                and not env.from_pixels and policy.out_keys[0] == "action"
                and env.reward_spec.dtype == torch.float32
                and env.reward_spec.shape == torch.Size([1])):
            return None
        dtype = env.observation_spec["observation"].dtype
        if dtype not in (torch.float32, torch.float64):
            return None
        return cls(env._env, "observation", torch.empty(0, dtype=dtype).numpy().dtype,
                   env.observation_spec["observation"].shape)

    def _obs(self, obs: Any) -> np.ndarray:
        return np.asarray(obs, dtype=self.obs_dtype).reshape(1, -1)

    def step(self, action: torch.Tensor
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(next_obs [1, d_s], reward [1] float32, terminated [1] bool, done [1] bool)``
        after ``action [1, D]``."""
        obs, reward, terminated, truncated, _ = self.env.step(action.reshape(-1).numpy())
        return (self._obs(obs), np.asarray(reward, dtype=np.float32).reshape(1),
                np.array([bool(terminated)]), np.array([bool(terminated) or bool(truncated)]))

    def reset(self) -> np.ndarray:
        """The first observation of a new episode, ``[1, d_s]``."""
        obs, _ = self.env.reset()
        return self._obs(obs)

    def write(self, td: TensorDictBase, obs: np.ndarray) -> None:
        """Write the observation ``obs [1, d_s]`` into the root ``td``."""
        _write_entries(td, self.keys, self.shapes, obs, ())


class _DirectGymVector:
    """gymnasium's synchronous vector env of ``N`` envs as the gymnasium tasks wrap it (TorchRL's
    ``GymWrapper`` with its ``VecGymEnvTransform``, same-step autoreset, at most an
    ``ExcludeTransform`` of info entries), stepped directly: the numbers
    ``step_and_maybe_reset`` gives (the observations in their spec's dtype, an ended env's
    final observation as its next one and its reset observation as the one acted on, the
    rewards rounded to float32, done = terminated or truncated; where every env ended in the
    same step, all reset once more, as TorchRL's wrapper resets them), without its
    tensordicts."""

    def __init__(self, env: Any, obs_dtype: np.dtype, shape: torch.Size):
        self.env, self.obs_dtype, self.shape = env, obs_dtype, shape
        self.n = shape[0]
        self._acting: np.ndarray | None = None  # the observations the last step left to act on

    @classmethod
    def of(cls, env: EnvBase, policy: GibbsBoltzmannPolicy) -> _DirectGymVector | None:
        """The direct stepper of ``env``, or None where it is not such a vector env."""
        import gymnasium
        from torchrl.envs import Compose, ExcludeTransform, GymWrapper, TransformedEnv
        from torchrl.envs.libs.gym import terminal_obs_reader
        from torchrl.envs.transforms import VecGymEnvTransform

        if type(env) is not TransformedEnv or type(env.base_env) is not GymWrapper:
            return None
        base, transform = env.base_env, env.transform
        parts = list(transform) if type(transform) is Compose else [transform]
        readers = base.info_dict_reader
        if not (len(env.batch_size) == 1 and base.batch_size == env.batch_size
                and len(readers) == 1 and type(readers[0]) is terminal_obs_reader
                and type(parts[0]) is VecGymEnvTransform and not parts[0].native_autoreset
                and parts[0].final_name == "final"
                and all(type(t) is ExcludeTransform for t in parts[1:])
                and not any(_REPLACEABLE & t.__dict__.keys() for t in [transform, *parts])
                and _plain(env, env.batch_size) and _plain(base, env.batch_size)):
            return None
        info = set(readers[0].info_spec.keys(True, True))
        excluded = {key for t in parts[1:] for key in t.excluded_keys}
        vec = base._env
        keys = list(env.observation_spec.keys(True, True))
        if not (excluded <= info and keys == ["observation"] and policy.in_keys == keys
                and policy.out_keys[0] == "action"
                and type(vec) is gymnasium.vector.SyncVectorEnv
                and vec.autoreset_mode == gymnasium.vector.AutoresetMode.SAME_STEP
                and isinstance(vec.single_observation_space, gymnasium.spaces.Box)
                and getattr(base, "_convert_actions_to_numpy", False)
                and base.wrapper_frame_skip == 1 and not base.from_pixels
                and base.reward_spec.dtype == torch.float32
                and base.reward_spec.shape == torch.Size([*env.batch_size, 1])):
            return None
        spec = env.observation_spec["observation"]
        if spec.dtype not in (torch.float32, torch.float64):
            return None
        return cls(vec, torch.empty(0, dtype=spec.dtype).numpy().dtype, spec.shape)

    def step(self, action: torch.Tensor
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(next_obs [N, d_s], reward [N] float32, terminated [N] bool, done [N] bool)``
        after ``action [N, D]``; an ended env's next observation is its final one."""
        obs, reward, terminated, truncated, info = self.env.step(
            action.reshape(self.n, -1).numpy())
        obs = np.array(obs, dtype=self.obs_dtype).reshape(self.n, -1)
        terminated = np.asarray(terminated, dtype=bool).reshape(self.n)
        done = terminated | np.asarray(truncated, dtype=bool).reshape(self.n)
        self._acting, nxt = obs, obs
        if done.any():  # same-step autoreset: obs holds the reset states there
            final, nxt = info["final_obs"], obs.copy()
            for i in np.flatnonzero(done):
                nxt[i] = np.asarray(final[i], dtype=self.obs_dtype).reshape(-1)
            if done.all():  # TorchRL's GymWrapper then resets all envs once more
                self._acting = np.array(self.env.reset()[0],
                                        dtype=self.obs_dtype).reshape(self.n, -1)
        return nxt, np.asarray(reward, dtype=np.float32).reshape(self.n), terminated, done

    def reset(self) -> np.ndarray:
        """The observations acted on after a step in which an env ended, ``[N, d_s]``: its
        reset state, the others' next ones (gymnasium reset it within the step)."""
        return self._acting

    def write(self, td: TensorDictBase, obs: np.ndarray) -> None:
        """Write the observations ``obs [N, d_s]`` into the root ``td``."""
        td.set("observation", torch.from_numpy(obs).reshape(self.shape))


class _DirectBullet:
    """One of this library's PyBullet envs as the tasks build it (a ``CrawlerEnv`` or
    ``ArmEnv`` itself, batch size ``[]``), stepped directly: the sim's step and reset that
    ``step_and_maybe_reset`` makes (``_advance``, ``_restart``), the observation entries the
    policy reads as the env writes them (``_observation``), the reward rounded to float32, done
    = terminated or truncated, without the tensordicts."""

    def __init__(self, env: EnvBase, keys: list[str], shapes: list[torch.Size]):
        self.env, self.keys, self.shapes = env, keys, shapes

    @classmethod
    def of(cls, env: EnvBase, keys: Sequence[Any]) -> _DirectBullet | None:
        """The direct stepper of ``env`` reading its float32 observation entries ``keys``, or
        None where it is not such an env: a ``CrawlerEnv`` or ``ArmEnv`` itself (a subclass
        may change what a step returns through any of its hooks), none of its step methods
        replaced on the instance."""
        from rrcc_torch.envs import ArmEnv, CrawlerEnv

        if not (type(env) in (CrawlerEnv, ArmEnv) and _plain(env)):
            return None
        spec, keys = env.observation_spec, list(keys)
        if not all(isinstance(k, str) and k in spec.keys() and spec[k].dtype == torch.float32
                   for k in keys):
            return None
        return cls(env, keys, [spec[k].shape for k in keys])

    def _obs(self) -> np.ndarray:
        values = self.env._observation()
        parts = [values[k].numpy().reshape(1, -1) for k in self.keys]
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

    def step(self, action: torch.Tensor
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(next_obs [1, d_s], reward [1] float32, terminated [1] bool, done [1] bool)``
        after ``action [1, D]``."""
        reward, info, truncated = self.env._advance(action.reshape(-1))
        return (self._obs(), np.array([reward], dtype=np.float32), np.array([info.terminated]),
                np.array([info.terminated or truncated]))

    def reset(self) -> np.ndarray:
        """The first observation of a new episode, ``[1, d_s]``."""
        self.env._restart()
        return self._obs()

    def write(self, td: TensorDictBase, obs: np.ndarray) -> None:
        """Write the observation ``obs [1, d_s]`` into the root ``td``, entry by entry."""
        _write_entries(td, self.keys, self.shapes, obs, ())


class _DirectArms:
    """This library's ``ArmBatchEnv`` itself (``N`` arms, none of its step methods replaced on
    the instance), stepped directly: the sims' step and the restart of the arms whose episode
    ended that ``step_and_maybe_reset`` makes (``_advance``, ``_restart``), the joint angles as
    the env writes them (``_observation``), without its tensordicts."""

    def __init__(self, env: EnvBase):
        self.env, self.n = env, env.num_envs
        self._done: np.ndarray | None = None  # the last step's done flags

    @classmethod
    def of(cls, env: EnvBase, policy: GibbsBoltzmannPolicy) -> _DirectArms | None:
        """The direct stepper of ``env``, or None where it is not such an env (or the policy
        reads other entries than the joint angles)."""
        from rrcc_torch.envs import ArmBatchEnv

        if not (type(env) is ArmBatchEnv and _plain(env, env.batch_size)
                and list(policy.in_keys) == ["joint_angles"] and policy.out_keys[0] == "action"):
            return None
        return cls(env)

    def _obs(self) -> np.ndarray:
        return self.env._observation()["joint_angles"].numpy()

    def step(self, action: torch.Tensor
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(next_obs [N, links], reward [N] float32, terminated [N] bool, done [N] bool)``
        after ``action [N, links]``."""
        reward, _, _, terminated, truncated = self.env._advance(action.reshape(self.n, -1))
        self._done = terminated | truncated
        return self._obs(), reward, terminated, self._done

    def reset(self) -> np.ndarray:
        """The observations acted on after a step in which an arm's episode ended, ``[N,
        links]``: those arms restarted, the others' next ones."""
        self.env._restart(np.flatnonzero(self._done))
        return self._obs()

    def write(self, td: TensorDictBase, obs: np.ndarray) -> None:
        """Write the joint angles ``obs [N, links]`` into the root ``td``."""
        td.set("joint_angles", torch.from_numpy(obs))


class _DirectSerial:
    """TorchRL's ``SerialEnv`` of ``N`` envs each of which one of the steppers above steps
    directly (``CrawlerEnv``, ``ArmEnv``, a plain ``GymEnv``), stepped directly, env by env:
    the numbers ``step_and_maybe_reset`` gives (each env's step, and the restart of those
    whose episode ended), without the tensordicts of the ``SerialEnv`` and its envs."""

    def __init__(self, parts: list[_DirectGym | _DirectBullet]):
        self.parts, self.n = parts, len(parts)
        self._next: tuple[np.ndarray, np.ndarray] | None = None  # the last step's obs, done

    @classmethod
    def of(cls, env: EnvBase, policy: GibbsBoltzmannPolicy) -> _DirectSerial | None:
        """The direct stepper of ``env``, or None where it is not such a ``SerialEnv`` (it is
        started here, as its first reset would start it)."""
        from torchrl.envs import SerialEnv

        if not (type(env) is SerialEnv and len(env.batch_size) == 1
                and _plain(env, env.batch_size)):
            return None
        if env.is_closed:
            env.start()
        parts = [_one_env_stepper(one, policy) for one in env._envs]
        if not all(parts) or len({(type(p), tuple(p.keys), tuple(p.shapes)) for p in parts}) > 1:
            return None
        return cls(parts)

    def step(self, action: torch.Tensor
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(next_obs [N, d_s], reward [N] float32, terminated [N] bool, done [N] bool)``
        after ``action [N, D]``, env ``i`` taking row ``i``."""
        rows = action.reshape(self.n, -1)
        steps = [part.step(rows[i]) for i, part in enumerate(self.parts)]
        out = tuple(np.concatenate(column) for column in zip(*steps, strict=True))
        self._next = (out[0], out[3])
        return out

    def reset(self) -> np.ndarray:
        """The observations acted on after a step in which an env ended, ``[N, d_s]``: the
        ended envs restarted, the others' next ones."""
        obs, done = self._next
        obs = obs.copy()
        for i in np.flatnonzero(done):
            obs[i] = self.parts[i].reset()[0]
        return obs

    def write(self, td: TensorDictBase, obs: np.ndarray) -> None:
        """Write the observations ``obs [N, d_s]`` into the root ``td``, entry by entry."""
        _write_entries(td, self.parts[0].keys, self.parts[0].shapes, obs, (self.n,))


_ONE = torch.Size([])  # the batch size of one env

# what step_and_maybe_reset runs on an env (a PyBullet one's hooks too): one of them set on
# the instance keeps the env on it
_REPLACEABLE = {"step_and_maybe_reset", "step", "reset", "maybe_reset", "_step", "_reset",
                "_step_proc_data", "_reset_proc_data", "_pack", "_observation", "_advance",
                "_restart", "_reset_sim"}


# a TorchRL gym wrapper's readers, which TorchRL itself binds on the instance
_READERS = {"read_obs", "read_reward", "read_action", "read_done", "_output_transform",
            "_reset_output_transform"}


def _own_readers(env: EnvBase) -> bool:
    """Whether each reader set on ``env`` itself is TorchRL's own method of ``env`` (as its
    wrappers bind them), not a replacement."""
    for name in _READERS & env.__dict__.keys():
        method = env.__dict__[name]
        module = getattr(getattr(method, "__func__", None), "__module__", None) or ""
        if getattr(method, "__self__", None) is not env or not module.startswith("torchrl."):
            return False
    return True


def _plain(env: EnvBase, batch_size: torch.Size = _ONE) -> bool:
    """Whether a direct stepper may stand in for ``env``'s ``step_and_maybe_reset``: the
    batch size ``batch_size`` (default ``[]``: one env) on the CPU, its only action entry
    ``"action"`` and reward entry ``"reward"``, none of the methods that step runs (its
    readers of what the wrapped env returns included) replaced on the instance."""
    return (env.batch_size == batch_size and env.action_keys == ["action"]
            and env.reward_keys == ["reward"] and env.device in (None, torch.device("cpu"))
            and not _REPLACEABLE & env.__dict__.keys() and _own_readers(env))


def _one_env_stepper(env: EnvBase, policy: GibbsBoltzmannPolicy
                     ) -> _DirectGym | _DirectBullet | None:
    """The direct stepper of one env (batch size ``[]``), or None where there is none."""
    return _DirectGym.of(env, policy) or (_DirectBullet.of(env, policy.in_keys)
                                          if policy.out_keys[0] == "action" else None)


def _direct_stepper(env: EnvBase, policy: GibbsBoltzmannPolicy) -> (
        _DirectGym | _DirectGymVector | _DirectBullet | _DirectSerial | _DirectArms | None):
    """How the loop steps ``env`` past ``step_and_maybe_reset``, or None where it does not."""
    return (_one_env_stepper(env, policy) or _DirectGymVector.of(env, policy)
            or _DirectSerial.of(env, policy) or _DirectArms.of(env, policy))


def _write_entries(td: TensorDictBase, keys: Sequence[str], shapes: Sequence[torch.Size],
                   obs: np.ndarray, batch: tuple[int, ...]) -> None:
    """Write the flat observations ``obs [max(1, N), d_s]`` into ``td`` entry by entry, each
    as ``[*batch, *shape]`` (the direct steppers' write)."""
    ends = np.cumsum([s.numel() for s in shapes])[:-1]
    for key, shape, part in zip(keys, shapes, np.split(obs, ends, axis=1), strict=True):
        td.set(key, torch.from_numpy(np.ascontiguousarray(part)).reshape(*batch, *shape))


def _numpy_obs(obs: torch.Tensor) -> np.ndarray:
    """Observations ``[N, d_s]`` as a contiguous float32 or float64 NumPy array."""
    if obs.dtype not in (torch.float32, torch.float64):
        obs = obs.to(torch.float32)
    return np.ascontiguousarray(obs.detach().numpy())
