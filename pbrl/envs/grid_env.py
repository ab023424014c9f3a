"""The render-free grid backend: N navigation envs in one process, as one TorchRL ``EnvBase``.

Same task rules as the SAPIEN env (``pbrl.envs.tasks.rules`` and the task's ``*Rules`` class), same
specs and TensorDict keys, ``obs_mode: state`` only. Nothing is rendered: an object is visible when
the geometric test of ``visibility.py`` (camera frustum, visibility distance, occlusion by walls and
furniture on the height map) says so. Every env lives in its own house and changes it on its own
schedule (every ``house_change_every`` of its episodes), so the batch never waits for a scene
rebuild. All per-step work is batched torch over the N envs; a reset loops over the envs that
reset (house draw, goal and start sampling), never over all envs per step.

Select it with ``env.backend=grid`` (``pbrl train experiment=cpu_quick`` does).
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from pbrl.envs.houses.generator import generate_house
from pbrl.envs.houses.house import House
from pbrl.envs.houses.presets import get_preset
from pbrl.envs.tasks import RULES
from pbrl.envs.tasks.rules import NavigationRules, parse_actions, uniform_reward
from pbrl.envs.tasks.visibility import ROUND_PART_EXTENTS, geometric_visibility
from pbrl.envs.torchrl_env import action_indices, reset_output, set_navigation_specs


class HouseCache:
    """Generated houses by seed, least recently used dropped first (a house and its grid cost ~50 ms).

    The houses live in one store for the whole process (``shared``, keyed by the whole preset and the
    seed; a house is not changed once built), which every cache reads: the demo's five fine-tunes of its first
    run draw the same 200 training houses, and generate them (and their distance fields, which
    ``DistanceFieldCache`` keeps per house) once instead of six times."""

    shared: OrderedDict[tuple[str, int], House] = OrderedDict()
    shared_max_items = 2048  # at least: a cache asking for more (``max_items``) raises the bound

    def __init__(self, preset, max_items: int = 512):
        self.preset, self.max_items = preset, max_items
        self._key = repr(preset)  # a frozen dataclass: every generation parameter, the splits included

    def get(self, seed: int) -> House:
        key = (self._key, int(seed))
        house = self.shared.get(key)
        if house is None:
            house = generate_house(seed, self.preset)
            house.grid  # noqa: B018  build the navigation grid once, here
            self.shared[key] = house
            while len(self.shared) > max(self.shared_max_items, self.max_items):
                self.shared.popitem(last=False)
        self.shared.move_to_end(key)
        return house


def cache_state() -> dict:
    """This process's generated houses and their distance fields, for a process it spawns
    (:func:`load_cache_state`): the demo's specialists, trained side by side in their own processes,
    then do not generate the first run's houses again."""
    from pbrl.envs.tasks.house_tensors import DistanceFieldCache

    return {"houses": list(HouseCache.shared.items()), "fields": DistanceFieldCache.export()}


def load_cache_state(state: dict) -> None:
    """Add the houses and fields of :func:`cache_state` (pickled together, so each field keeps its house)."""
    from pbrl.envs.tasks.house_tensors import DistanceFieldCache

    HouseCache.shared.update(state["houses"])
    DistanceFieldCache.load(state["fields"])


class GridNavigationEnv(EnvBase):
    """ObjectNav / FleeNav over ``num_envs`` envs without a simulator (see the module docstring).

    ``house_pool``: draw training houses from the first ``house_pool`` seeds of the split (a finite
    house set, as ProcTHOR-10k is; they are generated once and cached), or from the whole split.
    ``occlusion_rays`` (1, 2 or 4 per side of a face) and ``round_parts`` (``bbox`` | ``equal_area``)
    choose the geometric visibility model (``visibility.py``; docs/visibility.md compares them).
    """

    batch_locked = True
    #: a step of only some envs (TorchRL's ``_step``) computes visibility and the state for those only;
    #: False computes them for every env (``benchmarks/eval_throughput.py``'s baseline)
    partial_steps = True

    def __init__(
        self,
        task: str = "objectnav",
        num_envs: int = 1,
        *,
        house_preset: str = "procthor",
        house_split: str = "train",
        house_seeds: list[int] | None = None,
        houses: list | None = None,
        house_change_every: int = 10,
        house_pool: int | None = None,
        visible_pixel_fraction: float = 0.001,
        occlusion_rays: int = 1,
        round_parts: str = "bbox",
        device="cpu",
        seed: int | None = None,
        **rule_kwargs,
    ):
        if task not in RULES:
            raise ValueError(f"the grid backend runs tasks {sorted(RULES)}, not {task!r}")
        super().__init__(batch_size=torch.Size([int(num_envs)]), device=device)
        self.task = task
        self.preset = get_preset(house_preset)
        split = list(self.preset.seeds(house_split))
        self.house_split = house_split
        if house_seeds is not None:
            split = [int(s) for s in house_seeds]
        elif house_pool is not None:
            if int(house_pool) < 1:
                raise ValueError(f"house.pool must be >= 1, got {house_pool}")
            split = split[: int(house_pool)]
        self._seeds = split
        self._explicit = [h if isinstance(h, House) else House.from_json(h) for h in (houses or [])]
        self.house_change_every = max(int(house_change_every), 1)
        self.visible_pixel_fraction = visible_pixel_fraction
        if occlusion_rays not in (1, 2, 4) or isinstance(occlusion_rays, bool):
            raise ValueError(f"env.occlusion_rays must be 1, 2 or 4 (rays per side of a face), got {occlusion_rays}")
        if round_parts not in ROUND_PART_EXTENTS:
            raise ValueError(f"env.round_parts must be one of {sorted(ROUND_PART_EXTENTS)}, got {round_parts!r}")
        self.occlusion_rays, self.round_parts = int(occlusion_rays), round_parts
        self._houses = HouseCache(self.preset, max_items=max(512, 2 * int(num_envs)))
        n = int(num_envs)
        self.rules: NavigationRules = RULES[task](
            n,
            self.device,
            target_categories=self.preset.target_categories,
            grid_resolution=self.preset.grid_resolution,
            **rule_kwargs,
        )
        self.rules.ht.round_extent = ROUND_PART_EXTENTS[round_parts]
        # every (house, goal) field of the pool stays cached (a field costs ~20 ms, a reset needs one)
        pool = len(self._explicit) or len(self._seeds)
        self.rules.field_cache.max_items = max(self.rules.field_cache.max_items, 8 * n, 17 * min(pool, 1000))
        self.objectives = tuple(self.rules.OBJECTIVES)
        self.metric_keys = RULES[task].METRICS
        self.target_categories = list(self.preset.target_categories)
        self.max_episode_steps = self.rules.max_episode_steps
        self._episodes_in_house = np.zeros(n, np.int64)
        self._house_of = [None] * n
        self._seed_rngs(0 if seed is None else int(seed))
        set_navigation_specs(
            self,
            obs_mode="state",
            resolution=0,
            state_dim=self.rules.state_dim(),
            num_goals=len(self.target_categories) if task == "objectnav" else None,
            num_objectives=len(self.objectives),
            metric_keys=self.metric_keys,
            potential=self.rules.has_potential(),
        )

    # ------------------------------------------------------------------ seeding and houses
    def _seed_rngs(self, seed: int) -> None:
        """One numpy stream per env, from (seed, env index): a batch of N is N reproducible envs."""
        n = self.batch_size[0]
        self._rngs = [np.random.RandomState(np.random.SeedSequence([seed, i]).generate_state(1)[0]) for i in range(n)]
        self._episodes_in_house[:] = 0
        self._house_of = [None] * n
        self.rules.category_counts.clear()

    def _set_seed(self, seed: int | None):
        self._seed_rngs(0 if seed is None else int(seed))
        return seed

    def _next_house(self, i: int) -> House:
        if self._explicit:
            return self._explicit[int(self._rngs[i].randint(len(self._explicit)))]
        return self._houses.get(int(self._seeds[int(self._rngs[i].randint(len(self._seeds)))]))

    def _change_houses(self, idx: list[int], options: dict) -> None:
        for i in idx:
            if "house_seed" in options:
                house = self._houses.get(int(options["house_seed"]))
            elif self._house_of[i] is None or self._episodes_in_house[i] >= self.house_change_every:
                house = self._next_house(i)
            else:
                continue
            self._house_of[i] = house
            self._episodes_in_house[i] = 0
            self.rules.set_house(i, house)

    # ------------------------------------------------------------------ observation
    def _visibility(self, mask: torch.Tensor | None = None) -> torch.Tensor:
        """bool [N, O] at the current poses; only for the envs in the bool ``mask`` (False elsewhere)
        when given, as a partial reset needs (each pair's test is independent of the others)."""
        r = self.rules
        candidates = r.explored_objects()  # the goal's instances are targets: always among them
        if mask is not None:
            candidates = candidates & mask[:, None]
        return geometric_visibility(
            r.ht,
            r.pos,
            r.heading(),
            r.horizon,
            camera_height=r.camera_height,
            fov_degrees=r.fov_degrees,
            visibility_distance=r.visibility_distance,
            candidates=candidates,
            visible_fraction=self.visible_pixel_fraction,
            occlusion_patches=self.occlusion_rays,
        )

    def _observation(self, out: dict | None, envs: torch.Tensor | None = None) -> dict:
        """The step's (or reset's) output; ``envs`` (long [k]): the state rows of only those envs are
        computed, the others are zeros (a partial reset keeps their previous observation)."""
        r, n = self.rules, self.batch_size[0]
        if envs is None:
            state = r.state_obs()
        else:
            state = torch.zeros(n, r.state_dim(), device=self.device)
            state[envs] = r.state_obs(envs)
        td = {
            "state": state,
            **r.task_obs(),
            "pose": torch.stack([r.pos[:, 0], r.pos[:, 1], r.heading(), r.horizon], -1),
        }
        k = len(self.objectives)
        td["sub_rewards"] = torch.zeros(n, k, device=self.device) if out is None else out["sub_rewards"].float()
        td["task_reward"] = (torch.zeros(n, device=self.device) if out is None else out["task_reward"].float())[:, None]
        for m in self.metric_keys:
            v = None if out is None else out.get(m)
            td[m] = torch.zeros(n, 1, device=self.device) if v is None else v.float().reshape(n, 1)
        if r.has_potential():
            td["potential"] = r.potentials()
        return td

    # ------------------------------------------------------------------ TorchRL
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        n = self.batch_size[0]
        options = dict(kwargs.get("options") or {})
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(n).to(self.device)
        idx_t = torch.arange(n, device=self.device) if mask is None else mask.nonzero().flatten()
        idx = idx_t.tolist()
        self._change_houses(idx, options)
        self.rules.initialize_episodes(idx, self._rngs, options)
        self._episodes_in_house[idx] += 1
        self.rules.observe_reset(idx_t, self._visibility(mask))
        # a partial reset computes the state of its new episodes only: TorchRL's maybe_reset passes just
        # "_reset" here and keeps the other envs' observation from its own tensordict
        return reset_output(
            self._observation(None, None if mask is None else idx_t),
            tensordict,
            None if mask is None else ~mask,
            self.batch_size,
            self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = self.batch_size[0]
        a = parse_actions(action_indices(tensordict).reshape(-1), n, self.device)
        # TorchRL's rollout(break_when_all_done=True) steps only the envs in "_step" and keeps the last
        # step of the others: those finished their episode; they stay done and their output is unused
        active = tensordict.get("_step", None)
        if active is not None:
            active = active.reshape(n).to(self.device)
            self.rules.episode_done &= active
        self.rules.apply_action(a)
        # visibility and the state observation only where it is read: an evaluation's batch runs until its
        # longest episode ends, most envs long done by then (per-env results are independent of the others)
        partial = self.partial_steps and active is not None and not bool(active.all())
        out = self.rules.step_rewards(a, self._visibility(active if partial else None))
        td = self._observation(out, active.nonzero().flatten() if partial else None)
        reward = uniform_reward(out["sub_rewards"], out["task_reward"])
        term, trunc = out["terminated"].reshape(n, 1), out["truncated"].reshape(n, 1)
        if active is not None:
            self.rules.episode_done |= ~active
            term = term | ~active.reshape(n, 1)
        td.update(reward=reward.float().reshape(n, 1), terminated=term, truncated=trunc, done=term | trunc)
        return TensorDict(td, batch_size=self.batch_size, device=self.device)

    def state_dim(self) -> int:
        return self.rules.state_dim()
