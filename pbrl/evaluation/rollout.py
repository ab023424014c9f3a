"""Batched evaluation episodes: a policy under one fixed reward-weight vector ``w`` on fixed seeds.

Every weight configuration of a table (or a sweep, a Pareto sample, a path picture) runs the same
episode seeds, so its rows are comparable: batch ``b`` is reset with seed ``seed + b`` (a seeded reset
rebuilds the house drawn from that seed, the start pose and the goal), and holds ``num_envs``
episodes (ManiSkill's GPU backend; on the CPU backend ``num_envs`` is 1, so episode ``e`` has seed
``seed + e``). The episode loop is TorchRL's ``env.rollout``; ``w`` is a
:class:`~pbrl.envs.reward_weights.RewardWeightTransform` in ``fixed`` mode appended to the env.

Policies are TensorDict callables: a ``PromptableActorCritic`` policy operator (argmax or sampled
actions), TorchRL's ``RandomPolicy``, or :class:`ScriptedPolicy` (the privileged greedy agent).

Sampled actions of a policy that outputs ``logits`` come from :class:`EpisodeNoise`: episode ``e`` of a
table draws the same noise at each step whatever its row, batch or backend (common random numbers), so
two rows, or a grid table and its SAPIEN replay, differ by what ``w`` or the sensor changes and not by
which random numbers each episode happened to get.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.utils import ExplorationType, RandomPolicy, set_exploration_type

from pbrl.envs.reward_weights import RewardWeightTransform
from pbrl.envs.scripted import GreedyGeodesicAgent
from pbrl.envs.tasks.navigation import HouseNavigationEnv
from pbrl.envs.torchrl_env import NavigationTorchRLEnv

__all__ = [
    "EpisodeNoise",
    "EpisodeResult",
    "EpisodeRunner",
    "ScriptedPolicy",
    "RandomPolicy",
    "navigation_env",
    "with_fixed_weights",
]


@dataclass
class EpisodeResult:
    """One finished episode: summed sub-rewards, task return, end-of-episode metrics."""

    seed: int  # reset seed of the batch the episode ran in
    index: int  # env index inside that batch
    reward_weights: list[float]
    sub_rewards: dict[str, float]  # Σ_t r_k,t per objective
    task_reward: float  # Σ_t task reward
    metrics: dict[str, float]  # the env's metric keys at the last step
    steps: int
    house: dict | None = None  # {"preset", "seed"} where the env can tell
    goal: str | None = None
    start: dict | None = None  # {"position": [x, y], "heading": index} where the env can tell (replay)
    trajectory: TensorDictBase | None = field(default=None, repr=False)  # [T] steps of env.rollout

    def to_json(self) -> dict:
        """Everything but the trajectory, as JSON-ready values."""
        return {
            "seed": self.seed,
            "index": self.index,
            "reward_weights": self.reward_weights,
            "sub_rewards": self.sub_rewards,
            "task_reward": self.task_reward,
            "metrics": self.metrics,
            "steps": self.steps,
            "house": self.house,
            "goal": self.goal,
            "start": self.start,
        }


def navigation_env(env: EnvBase) -> HouseNavigationEnv | None:
    """The ManiSkill task under a (transformed) TorchRL env, or ``None`` (e.g. inside ``ParallelEnv`` workers)."""
    base = _base(env)
    return base.env if isinstance(base, NavigationTorchRLEnv) else None


def with_fixed_weights(env: EnvBase, weights: Sequence[float] | torch.Tensor) -> TransformedEnv:
    """``env`` with ``w`` fixed for every episode (observation ``reward_weights``, scalar ``reward``).

    ``env`` must not carry a RewardWeightTransform of its own (``make_env(reward_weights={"mode": "none"})``);
    the inner transforms (``InitTracker``, recurrent primer) are kept as they are, not cloned.
    """
    w = torch.as_tensor(weights, dtype=torch.float32)
    return TransformedEnv(env, RewardWeightTransform("fixed", w, num_objectives=int(w.shape[-1])), auto_unwrap=False)


class ScriptedPolicy:
    """:class:`~pbrl.envs.scripted.GreedyGeodesicAgent` as a TensorDict policy (writes ``action``).

    It reads the task's tensors (an oracle): the env must be in this process, not a ParallelEnv worker.
    """

    def __init__(self, env: EnvBase, random_prob: float = 0.0):
        nav = navigation_env(env)
        if nav is None:
            raise ValueError("the scripted policy needs the navigation task in this process (not a ParallelEnv)")
        self.agent = GreedyGeodesicAgent(nav, random_prob=random_prob)

    def reseed(self, seed: int) -> None:
        self.agent.gen.manual_seed(int(seed))

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        return td.set("action", self.agent.act().to(td.device).reshape(td.batch_size))


def _active_rows(td: TensorDictBase) -> torch.Tensor | None:
    """long [k]: the envs that TorchRL's ``rollout(break_when_all_done=True)`` still steps (its
    ``"_step"`` mask), or None when it steps them all."""
    mask = td.get("_step", None)
    if mask is None:
        return None
    mask = mask.reshape(-1)
    return None if bool(mask.all()) else mask.nonzero().flatten()


def on_active_rows(
    fn: Callable[[TensorDictBase, torch.Tensor | None], TensorDictBase],
    td: TensorDictBase,
    in_keys: Sequence | None = None,
):
    """``fn(td, rows)`` on only the rows of ``td`` that the rollout still steps, its output set in ``td``.

    An evaluation batch runs until its longest episode ends (a time-out: T steps), by when most of its
    envs are long done; their actions are ignored and the rollout keeps their last step, so the policy
    need not run on them. ``in_keys``: the entries ``fn`` reads (None: all), the only ones gathered for
    the active rows; what ``fn`` writes goes back to those rows in new tensors (the rollout's stored
    steps may share the old ones), the finished rows keep what they held (new keys: zeros). ``rows``
    is None when every row is active (``fn`` then gets ``td`` itself)."""
    rows = _active_rows(td)
    if rows is None:
        return fn(td, None)
    sub = (td if in_keys is None else td.select(*in_keys, strict=False))[rows]
    read = set(sub.keys(True, True)) if in_keys is not None else set()
    out = fn(sub, rows)
    for key in out.keys(True, True):
        if key in read:
            continue  # read, not written: td holds it already
        v = out.get(key)
        held = td.get(key, None)  # a new tensor, not written in place: the rollout's earlier steps may share it
        full = (
            torch.zeros((*td.batch_size, *v.shape[1:]), dtype=v.dtype, device=v.device)
            if held is None
            else held.clone()
        )
        full[rows] = v
        td.set(key, full)
    return td


class ActiveRows:
    """A TensorDict policy run on only the envs that the rollout still steps (:func:`on_active_rows`);
    per env the same outputs as on the whole batch (up to float rounding of very small batches)."""

    def __init__(self, policy: Callable[[TensorDictBase], TensorDictBase]):
        self.policy = policy

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        return on_active_rows(lambda sub, rows: self.policy(sub), td, getattr(self.policy, "in_keys", None))


class EpisodeNoise:
    """Sampled actions by the Gumbel-max trick from per-episode noise streams.

    ``argmax(logits + g)`` with ``g`` standard Gumbel noise is an exact sample of the categorical
    distribution over ``softmax(logits)``; here ``g`` for episode ``e`` at step ``t`` is drawn from a
    generator seeded by ``(seed, e)`` alone, so the same episode of two tables (two rows of a K+1 table,
    or a grid table and its SAPIEN replay) gets the same noise at every step: where the two policies'
    action distributions agree, so do their actions. Wraps a policy that writes ``logits`` (and an
    ``action`` index or one-hot); its own sample is replaced, with ``action_log_prob`` to match.
    """

    def __init__(
        self,
        policy: Callable[[TensorDictBase], TensorDictBase],
        seed: int,
        episodes: Sequence[int],
        steps: int,
        active_only: bool = False,
    ):
        self.policy, self.seed, self.episodes, self.steps = policy, int(seed), [int(e) for e in episodes], int(steps)
        self.active_only = active_only  # the policy on the rollout's active envs only (on_active_rows)
        self.noise: torch.Tensor | None = None  # [B, steps, A], drawn at the first call (A from the logits)
        self.t = 0

    def _draw(self, num_actions: int) -> torch.Tensor:
        rows = []
        for e in self.episodes:
            state = np.random.SeedSequence([self.seed & 0xFFFFFFFF, e & 0xFFFFFFFF]).generate_state(2, np.uint64)
            g = torch.Generator().manual_seed(int(state[0] >> np.uint64(1)))
            u = torch.rand(self.steps, num_actions, generator=g, dtype=torch.float64).clamp_(1e-12, 1 - 1e-12)
            rows.append(-torch.log(-torch.log(u)))
        return torch.stack(rows).float()

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        if self.active_only:
            return on_active_rows(self._sample, td, getattr(self.policy, "in_keys", None))
        return self._sample(td, None)

    def _sample(self, td: TensorDictBase, rows: torch.Tensor | None) -> TensorDictBase:
        """The policy's output on ``td`` with its action drawn from the noise of the envs ``rows``
        (None: all envs of the batch)."""
        td = self.policy(td)
        if "logits" not in td.keys():
            return td
        logits = td["logits"]
        flat = logits.reshape(-1, logits.shape[-1])
        if self.noise is None:
            self.noise = self._draw(flat.shape[-1]).to(flat.device)
        n = self.noise.shape[0] if rows is None else len(rows)
        if self.t >= self.steps or flat.shape[0] != n:
            raise RuntimeError(
                f"episode noise for {self.noise.shape[0]} envs x {self.steps} steps, asked for step {self.t}"
            )
        noise = self.noise[:, self.t] if rows is None else self.noise[rows, self.t]
        idx = (flat + noise).argmax(-1)
        self.t += 1
        logp = torch.log_softmax(flat, -1).gather(-1, idx[:, None]).squeeze(-1)
        action = td["action"]
        if action.shape == logits.shape:  # one-hot actions
            new = torch.nn.functional.one_hot(idx, flat.shape[-1]).to(action.dtype).reshape(action.shape)
        else:
            new = idx.to(action.dtype).reshape(action.shape)
        td.set("action", new)
        if "action_log_prob" in td.keys():
            td.set("action_log_prob", logp.reshape(td["action_log_prob"].shape).to(td["action_log_prob"].dtype))
        return td


class EpisodeRunner:
    """Run ``policy`` in ``env`` for N episodes on fixed seeds under a given fixed ``w``.

    Args:
        env: the TorchRL env without reward weights (what the policy needs besides: ``InitTracker``
            and the recurrent primer for the actor-critic).
        policy: a TensorDict callable; one with ``reseed(seed)`` is reseeded per batch. Sampled actions
            of a policy with ``logits`` draw from per-episode noise (:class:`EpisodeNoise`: episode ``e``
            of a table gets the same noise in every row and backend); ``RandomPolicy`` draws from
            torch's RNG, seeded per batch (forked, so the caller's RNG is untouched). The same seed
            gives the same episodes.
        objectives: names of the K sub-rewards (``env.objectives`` of the task).
        metric_keys, max_steps: the task's episode metrics and T; read from the task when it lives in
            this process, required otherwise (a ``ParallelEnv``, whose workers each hold one env).
        deterministic: argmax actions (TorchRL ``ExplorationType.DETERMINISTIC``) or sampled ones.
        keep_trajectory: keep each episode's steps (``pose``, ``rgb``, ``action``, ``next`` …) on its result.
        on_episode: called with every finished :class:`EpisodeResult` (with its trajectory), e.g. a recorder.
    """

    def __init__(
        self,
        env: EnvBase,
        policy: Callable[[TensorDictBase], TensorDictBase],
        objectives: Sequence[str],
        *,
        metric_keys: Sequence[str] | None = None,
        max_steps: int | None = None,
        deterministic: bool = True,
        keep_trajectory: bool = False,
        on_episode: Callable[[EpisodeResult], None] | None = None,
    ):
        self.env = env
        self.policy = policy
        self.objectives = tuple(objectives)
        self.nav = navigation_env(env)
        self.rules = task_rules(env)  # the task (both backends in this process): houses and goal names
        base = _base(env)  # the SAPIEN wrapper or the grid env (both know their metrics and T)
        if metric_keys is None:
            if not hasattr(base, "metric_keys"):
                raise ValueError("pass metric_keys: they cannot be read from this env")
            metric_keys = base.metric_keys
        self.metric_keys = tuple(metric_keys)
        self.deterministic = deterministic
        self.keep_trajectory = keep_trajectory or on_episode is not None
        self.on_episode = on_episode
        self.max_steps = max_steps or getattr(self.nav if self.nav is not None else base, "max_episode_steps", None)

    @property
    def house_preset(self) -> str | None:
        """The house preset the env builds its episodes' houses from, where the task is in this process."""
        holder = self.nav if self.nav is not None else _base(self.env)
        preset = getattr(holder, "preset", None)
        return getattr(preset, "name", None)

    @property
    def batch_size(self) -> int:
        return max(1, self.env.batch_size.numel())

    def run(
        self,
        weights: Sequence[float] | torch.Tensor,
        episodes: int,
        seed: int = 0,
        progress=None,
        max_steps: int | None = None,
        starts: Sequence[dict] | None = None,
        first: int = 0,
    ) -> list[EpisodeResult]:
        """``episodes`` results under ``w = weights``; ``progress``: a tqdm bar to advance per episode.
        ``starts``: reset options per episode (``episode_options``' keys; e.g. another backend's episodes,
        ``pbrl eval replay=``), episode ``e`` with reset seed ``seed + e``; needs one env per batch.
        ``first``: run the table's episodes ``first, first + 1, …`` (a multiple of the batch size: batch
        ``first / batch_size`` onwards), the same episodes that a run from 0 gives there."""
        w, horizon = self.check_run(weights, episodes, max_steps, starts, first)
        env = with_fixed_weights(self.env, w)
        results: list[EpisodeResult] = []
        batch = first // self.batch_size
        while len(results) < episodes:
            options = None if starts is None else starts[batch]
            first = batch * self.batch_size  # this batch's episodes of the table: first, first + 1, ...
            keys = (seed, range(first, first + self.batch_size))
            for r in self._run_batch(env, seed + batch, horizon + 1, options, keys)[: episodes - len(results)]:
                results.append(r)
                if self.on_episode is not None:
                    self.on_episode(r)
                if not self.keep_trajectory:
                    r.trajectory = None
                if progress is not None:
                    progress.update(1)
            batch += 1
        return results

    def check_run(self, weights, episodes: int, max_steps=None, starts=None, first: int = 0):
        """:meth:`run`'s checks, before any episode: returns ``w`` as a tensor and the horizon T."""
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        if first < 0 or first % self.batch_size:
            raise ValueError(f"first episode {first} is not a multiple of the batch size {self.batch_size}")
        if starts is not None and (self.batch_size != 1 or len(starts) < first + episodes):
            raise ValueError(
                f"replayed starts need one env per batch and one start per episode "
                f"(batch {self.batch_size}, {len(starts)} starts for episodes {first}..{first + episodes - 1})"
            )
        w = torch.as_tensor(weights, dtype=torch.float32)
        if w.shape != (len(self.objectives),):
            raise ValueError(
                f"reward weights must have K={len(self.objectives)} entries ({', '.join(self.objectives)}), "
                f"got shape {tuple(w.shape)}"
            )
        horizon = max_steps or self.max_steps
        if horizon is None:
            raise ValueError("pass max_steps: the episode length cannot be read from this env")
        return w, horizon

    def run_many(
        self, weights: Sequence[Sequence[float]], episodes: int, seed: int = 0, progress=None
    ) -> list[list[EpisodeResult]]:
        """:meth:`run` for each ``w`` of ``weights`` in turn (a process-shared runner runs them side by side)."""
        return [self.run(w, episodes, seed=seed, progress=progress) for w in weights]

    def run_rows(
        self,
        weights: Sequence[Sequence[float]],
        episodes: int,
        seed: int = 0,
        progress=None,
        starts: Sequence[dict] | None = None,
        on_results: Callable[[int, list[EpisodeResult]], None] | None = None,
    ) -> list[list[EpisodeResult]]:
        """:meth:`run_many`'s results, run episode-major: each env batch runs under every ``w`` before
        the next batch starts. The rows of one replayed episode thus follow one another in one env, and
        the SAPIEN env builds that episode's house once for all of them instead of once per row
        (``HouseNavigationEnv._holds_house``). ``on_results(j, results)``: each batch's episodes of
        row ``j`` as they finish (e.g. a log)."""
        for w in weights:
            self.check_run(w, episodes, None, starts)
        out: list[list[EpisodeResult]] = [[] for _ in weights]
        for first, count in batch_units(episodes, self.batch_size):
            for j, w in enumerate(weights):
                results = EpisodeRunner.run(self, w, count, seed=seed, progress=progress, starts=starts, first=first)
                out[j].extend(results)
                if on_results is not None:
                    on_results(j, results)
        return out

    def run_each(
        self,
        weights: Sequence[Sequence[float]] | torch.Tensor,
        seed: int = 0,
        max_steps: int | None = None,
        shared_start: bool = False,
    ) -> list[EpisodeResult]:
        """One episode per row of ``weights`` (n, K): the batch's envs each under their own ``w``.

        Row ``i`` runs in batch ``i // batch_size`` (reset seed ``seed + i // batch_size``), env
        ``i % batch_size``; a batched env thus rolls out ``batch_size`` prompts at once instead of one.
        With ``batch_size`` 1, row ``i`` is ``run(weights[i], 1, seed + i)``. ``shared_start``: every
        row starts the same episode (house, goal, start pose: the one the first env draws on ``seed``),
        so that the episodes differ only by what the prompts make the policy do.
        """
        w = torch.as_tensor(weights, dtype=torch.float32)
        if w.ndim != 2 or w.shape[1] != len(self.objectives) or w.shape[0] < 1:
            raise ValueError(f"weights must be (n >= 1, K={len(self.objectives)}), got shape {tuple(w.shape)}")
        horizon = max_steps or self.max_steps
        if horizon is None:
            raise ValueError("pass max_steps: the episode length cannot be read from this env")
        b, results = self.batch_size, []
        options = self.episode_options(seed) if shared_start else None
        for start in range(0, w.shape[0], b):
            chunk = w[start : start + b]
            table = torch.cat([chunk, chunk[-1:].expand(b - chunk.shape[0], -1)])  # pad a short last batch
            transform = RewardWeightTransform("list", table, num_objectives=table.shape[1], list_order="cycle")
            env = TransformedEnv(self.env, transform, auto_unwrap=False)
            keys = (seed, range(start, start + b))
            for r in self._run_batch(env, seed + start // b, horizon + 1, options, keys)[: chunk.shape[0]]:
                if self.on_episode is not None:
                    self.on_episode(r)
                if not self.keep_trajectory:
                    r.trajectory = None
                results.append(r)
        return results

    def episode_options(self, seed: int) -> dict:
        """The reset options that start every env in the episode the first env draws on ``seed``
        (house, start position and heading, ObjectNav goal): read from the task after one reset."""
        rules = task_rules(self.env)
        if rules is None:
            raise ValueError("shared starts need the navigation task in this process (not a ParallelEnv)")
        self.env.set_seed(seed)
        self.env.reset()
        goal = rules.target_categories[int(rules.goal[0])] if hasattr(rules, "goal") else None
        return reset_options(rules.houses[0].seed, rules.pos[0].tolist(), rules.heading_idx[0], goal)

    def _run_batch(
        self, env: EnvBase, seed: int, horizon: int, options: dict | None, noise_keys: tuple
    ) -> list[EpisodeResult]:
        """One batch reset with ``seed``; ``noise_keys`` = (table seed, its episodes' numbers) keys the
        sampled actions' :class:`EpisodeNoise` (sampling only)."""
        exploration = ExplorationType.DETERMINISTIC if self.deterministic else ExplorationType.RANDOM
        # a network (a TensorDict module) steps only the envs still in an episode, where torch runs on one
        # thread (an evaluation process per core): 1.14x episodes/s there, but 0.92x on two threads, whose
        # whole-batch matmuls run in parallel and the gather and scatter of the rows do not
        # (benchmarks/eval_throughput.py). The scripted and random policies act on the whole batch (they
        # read the env or draw from one RNG stream).
        active_only = isinstance(self.policy, TensorDictModuleBase) and torch.get_num_threads() == 1
        if self.deterministic:
            policy = ActiveRows(self.policy) if active_only else self.policy
        else:
            policy = EpisodeNoise(self.policy, *noise_keys, horizon, active_only=active_only)
        with torch.random.fork_rng(devices=[]), set_exploration_type(exploration), torch.no_grad():
            torch.manual_seed(seed)
            if hasattr(self.policy, "reseed"):
                self.policy.reseed(seed)
            env.set_seed(seed)
            start = env.reset() if options is None else env.reset(options=options)
            houses = self._houses()  # the houses the episodes start in
            starts = self._starts()
            td = env.rollout(
                horizon,
                policy,
                break_when_any_done=False,
                break_when_all_done=True,
                auto_reset=False,
                tensordict=start,
            )
        td = td.reshape(self.batch_size, -1)  # [B, T] whatever the env's batch shape
        done = td["next", "done"].reshape(self.batch_size, -1)
        if not done.any(-1).all():
            raise RuntimeError(f"an episode of seed {seed} did not end within {horizon} steps")
        ends = done.float().argmax(-1)  # first done per env; later steps belong to the next episode
        out = []
        for b, end in enumerate(ends.tolist()):
            steps = td[b, : end + 1]
            nxt = steps["next"]
            out.append(
                EpisodeResult(
                    seed=seed,
                    index=b,
                    reward_weights=[round(float(x), 6) for x in steps[0]["reward_weights"]],
                    sub_rewards={k: float(v) for k, v in zip(self.objectives, nxt["sub_rewards"].sum(0).tolist())},
                    task_reward=float(nxt["task_reward"].sum()),
                    metrics={m: float(nxt[m][-1]) for m in self.metric_keys},
                    steps=end + 1,
                    house=houses[b] if houses else None,
                    goal=self._goal(steps, b),
                    start=starts[b] if starts else None,
                    trajectory=steps,
                )
            )
        return out

    def _houses(self) -> list[dict] | None:
        """Each env's house now ({preset, seed}), or None where the task is not in this process."""
        if self.rules is None or not self.rules.houses or self.rules.houses[0] is None:
            return None
        return [{"preset": h.preset, "seed": int(h.seed)} for h in self.rules.houses]

    def _starts(self) -> list[dict] | None:
        """Each env's start pose now ({position, heading}), or None where the task is not in this process."""
        if self.rules is None or not self.rules.houses or self.rules.houses[0] is None:
            return None
        pos, heading = self.rules.pos.tolist(), self.rules.heading_idx.tolist()
        return [{"position": [float(x) for x in p], "heading": int(h)} for p, h in zip(pos, heading)]

    def _goal(self, steps: TensorDictBase, b: int) -> str | None:
        if self.rules is None or "goal" not in steps.keys():
            return None
        return self.rules.target_categories[int(steps[0]["goal"])]


def batch_units(episodes: int, batch_size: int) -> list[tuple[int, int]]:
    """``(first, count)`` per env batch of a run of ``episodes`` (what processes share out)."""
    return [(f, min(batch_size, episodes - f)) for f in range(0, episodes, batch_size)]


def reset_options(house_seed, position, heading, goal: str | None = None) -> dict:
    """The reset options that start an episode in a given house, at a given pose, with an ObjectNav goal
    (``goal`` None: FleeNav, no goal)."""
    options = {
        "house_seed": int(house_seed),
        "start_position": [float(x) for x in position],
        "start_heading": int(heading),
    }
    if goal is not None:
        options["goal_category"] = str(goal)
    return options


def task_rules(env: EnvBase):
    """The task rules (``NavigationRules``) of a (transformed) grid or SAPIEN env in this process, or None."""
    from pbrl.envs.grid_env import GridNavigationEnv

    base = _base(env)
    if isinstance(base, NavigationTorchRLEnv):
        return base.env.rules
    return base.rules if isinstance(base, GridNavigationEnv) else None  # e.g. a ParallelEnv: in its workers


def _base(env: EnvBase) -> EnvBase:
    while isinstance(env, TransformedEnv):
        env = env.base_env
    return env
