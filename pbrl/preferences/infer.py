"""``pbrl infer``: the reward weights w ∈ Δ_K for one person, by one method, saved as JSON.

    pbrl infer method=demonstration checkpoint=runs/x/last.pt demonstrations=demos.mcap
    pbrl infer method=pairwise scenario=urgent comparisons.num_queries=100
    pbrl infer method=group scenario=quiet_operation comparisons.group_size=5 comparisons.num_queries=10
    pbrl infer method=language instruction="I'm late, find my keys quickly"

Data per method (``pbrl/configs/infer.yaml`` documents every key):

* ``demonstration``: the frozen policy of ``checkpoint`` and a demonstrations file or directory
  (``.mcap`` episodes from :mod:`pbrl.data`, or ``.pt`` TensorDicts saved with ``torch.save``);
  without one, the simulated user of ``scenario`` demonstrates by rolling out the policy at its
  expert weights.
* ``pairwise`` / ``group``: the simulated user of ``scenario`` labels queries whose trajectories
  are episodes of the policy (``comparisons.rollouts=env``) or synthetic sub-reward vectors
  (``synthetic``, :mod:`pbrl.preferences.synthetic`).
* ``language``: ``instruction`` through the paper's prompt template, answered by the offline
  sentence-embedding backend or any OpenAI-compatible endpoint (``language.backend=chat``).

Without ``checkpoint`` the policy is randomly initialised (``random_policy`` config); the JSON says
so. The JSON holds ``w``, ``weights`` (by objective name), ``uncertainty``, ``method`` and
``metadata`` (checkpoint hash, data, scenario and cosine similarity to its expert weights, timings).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from pbrl.preferences.estimate import WeightEstimate

METHODS = ("demonstration", "pairwise", "group", "language")


# ----------------------------------------------------------------------------- the policy
class Policy:
    """The frozen policy and its env for rollouts: from a checkpoint, or randomly initialised.

    ``lazy``: build a random policy with the first rollout env rather than from a probe env."""

    def __init__(self, cfg: DictConfig, *, lazy: bool = False):
        self.checkpoint = cfg.checkpoint
        if cfg.checkpoint:
            from pbrl.training.checkpoint import load_policy

            bundle = load_policy(cfg.checkpoint)
            if cfg.task and bundle.task != cfg.task:
                raise ValueError(f"checkpoint {cfg.checkpoint} is a {bundle.task!r} policy, but task={cfg.task!r}")
            self.actor_critic, self.task, self.objectives = bundle.actor_critic, bundle.task, tuple(bundle.objectives)
            self._make_env = lambda **over: bundle.make_env(**over)
            self.metadata = {"policy": "checkpoint", "checkpoint": str(bundle.path), "sha256": bundle.sha256,
                             "step": bundle.step}
        else:
            self.task = cfg.task
            self._env_cfg = {**OmegaConf.to_container(cfg.random_policy.env, resolve=True), "task": cfg.task}
            self._model_cfg = OmegaConf.to_container(cfg.random_policy.model, resolve=True)
            self._seed = int(cfg.seed)
            self.actor_critic = None      # built on the first env (its specs give the sizes)
            self._make_env = self._random_policy_env
            self.metadata = {"policy": "random-init (no checkpoint: weights are NOT a trained policy's)",
                             "model": self._model_cfg}
            if not lazy:
                self._random_policy_env().close()

    def _random_policy_env(self, **over):
        from torchrl.envs import Compose, InitTracker, TransformedEnv

        from pbrl.envs.torchrl_env import make_env
        from pbrl.modules import make_actor_critic

        env = make_env({**self._env_cfg, **over, "reward_weights": {"mode": "none"}})
        if self.actor_critic is None:
            torch.manual_seed(self._seed)
            self.actor_critic = make_actor_critic(self._model_cfg, env.observation_spec, env.action_spec,
                                                  num_objectives=len(env.objectives)).eval().requires_grad_(False)
            self.objectives = tuple(env.objectives)
        return TransformedEnv(env, Compose(InitTracker(), self.actor_critic.recurrent_state_primer()))

    def runner(self, max_steps: int, policy=None):
        """An EpisodeRunner with sampled actions and trajectories, w fixed per episode."""
        from pbrl.evaluation.rollout import EpisodeRunner

        env = self._make_env(reward_weights={"mode": "none"}, max_steps=int(max_steps))
        return EpisodeRunner(env, policy or self.actor_critic.get_policy_operator(), self.objectives,
                             deterministic=False, keep_trajectory=True)


# ----------------------------------------------------------------------------- data
def load_demonstrations(path: str | Path, *, task: str | None = None, objectives=None) -> list:
    """Demonstration episodes from ``.mcap`` (pbrl.data) or ``.pt`` files, or a directory of them."""
    from tensordict import TensorDictBase

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no demonstrations at {p}")
    files = sorted(x for x in p.iterdir() if x.suffix in (".mcap", ".pt")) if p.is_dir() else [p]
    if not files:
        raise ValueError(f"empty dataset: {p} holds no .mcap or .pt demonstration files")
    episodes = []
    for f in files:
        if f.suffix == ".mcap":
            from pbrl.data import EpisodeDataset

            episodes.extend(EpisodeDataset(f, task=task, objectives=list(objectives) if objectives else None))
        elif f.suffix == ".pt":
            data = torch.load(f, map_location="cpu", weights_only=False)
            items = data if isinstance(data, (list, tuple)) else [data]
            for i, td in enumerate(items):
                if not isinstance(td, TensorDictBase):
                    raise ValueError(f"{f}: item {i} is a {type(td).__name__}, not a TensorDict of a demonstration")
            episodes.extend(items)
        else:
            raise ValueError(f"{f}: unknown demonstration format {f.suffix!r}; use .mcap or .pt")
    if not episodes:
        raise ValueError(f"empty dataset: {p} holds no demonstration episodes")
    return episodes


def _scenario(task: str, key: str | None):
    from pbrl.preferences.scenarios import load_scenarios

    scenarios = {s.key: s for s in load_scenarios(task)}
    if key is None:
        raise ValueError(f"this method needs data: give scenario=<{'|'.join(scenarios)}> for a simulated user")
    if key not in scenarios:
        raise ValueError(f"unknown scenario {key!r} for {task}; choose one of {sorted(scenarios)}")
    return scenarios[key]


def _user(cfg, scenario):
    from pbrl.preferences.simulated_users import SimulatedUser

    u = cfg.user
    return SimulatedUser(scenario.expert_weights, rationality=u.rationality, skip_margin=u.skip_margin,
                         alpha=u.alpha, objectives=scenario.objectives, seed=int(cfg.seed))


# ----------------------------------------------------------------------------- methods
def _demonstration(cfg, meta) -> WeightEstimate:
    from pbrl.preferences.demonstration import DemonstrationLearner, NoisyPolicy, PolicyDemonstrator

    policy = Policy(cfg)
    meta.update(policy.metadata)
    d = cfg.demonstration
    if cfg.demonstrations:
        demos = load_demonstrations(cfg.demonstrations, task=policy.task, objectives=policy.objectives)
        meta["data"] = str(cfg.demonstrations)
    else:
        sc = _scenario(policy.task, cfg.scenario)
        noisy = NoisyPolicy(policy.actor_critic.get_policy_operator(), policy.actor_critic.config["resolved"]["num_actions"],
                            cfg.user.action_noise, seed=int(cfg.seed))
        hook = PolicyDemonstrator(policy.runner(d.episode_steps, noisy), seed=int(cfg.seed))
        demos = [_user(cfg, sc).demonstrate(hook) for _ in range(int(d.num_demonstrations))]
        meta["data"] = (f"simulated user {sc.key!r}: {d.num_demonstrations} rollout(s) of the policy at its expert "
                        f"weights, action noise {cfg.user.action_noise}")
    learner = DemonstrationLearner(policy.actor_critic, num_starts=d.num_starts, max_steps=d.max_steps, lr=d.lr,
                                   objectives=policy.objectives, seed=int(cfg.seed))
    return learner.fit(demos)


def _comparisons(cfg, meta) -> WeightEstimate:
    from pbrl.preferences.group import GroupComparisonLearner
    from pbrl.preferences.pairwise import PairwiseLearner
    from pbrl.preferences.sessions import run_group_session, run_pairwise_session

    c = cfg.comparisons
    if c.rollouts == "env":
        from pbrl.preferences.policy_rollouts import PolicyRollouts

        policy = Policy(cfg, lazy=True)
        meta.update(policy.metadata)
        rollout = PolicyRollouts(policy.runner(c.episode_steps), seed=int(cfg.seed), pool_size=c.pool_size)
        task, objectives = policy.task, policy.objectives
        meta["trajectories"] = (f"episodes of the policy ({c.episode_steps} steps max)"
                                + (f", nearest of a pool of {c.pool_size}" if c.pool_size else ", one per query weight"))
    elif c.rollouts == "synthetic":
        from pbrl.preferences.synthetic import fleenav_model, objectnav_model

        model = {"objectnav": objectnav_model, "fleenav": fleenav_model}[cfg.task]()
        task, objectives = cfg.task, model.objectives
        rng = np.random.default_rng(int(cfg.seed))
        rollout = lambda w: model.sample(w, rng)  # noqa: E731
        meta["trajectories"] = "synthetic sub-reward vectors (pbrl/preferences/synthetic.py), not policy rollouts"
    else:
        raise ValueError(f"comparisons.rollouts must be 'env' or 'synthetic', got {c.rollouts!r}")
    sc = _scenario(task, cfg.scenario)
    if tuple(sc.objectives) != tuple(objectives):
        raise ValueError(f"scenario objectives {sc.objectives} differ from the policy's {objectives}")
    user = _user(cfg, sc)
    kw = dict(estimator=c.estimator, rationality=cfg.user.rationality, seed=int(cfg.seed))
    if cfg.method == "pairwise":
        session = run_pairwise_session(PairwiseLearner(**kw), rollout, user, int(c.num_queries), active=c.active,
                                       seed=int(cfg.seed), objectives=tuple(objectives))
    else:
        learner = GroupComparisonLearner(alpha=cfg.user.alpha, delta=c.delta, **kw)
        session = run_group_session(learner, rollout, user, int(c.num_queries), int(c.group_size), active=c.active,
                                    seed=int(cfg.seed), objectives=tuple(objectives))
        meta["group_size"] = int(c.group_size)
    if int(c.num_queries) not in session.estimates:
        raise ValueError(f"all {c.num_queries} queries were skipped by the simulated user: no label to learn from")
    meta["labelled"] = int(session.data.num_labelled)
    return session.estimates[int(c.num_queries)]


def _language(cfg, meta) -> WeightEstimate:
    from pbrl.preferences.language import LanguageLearner

    lang = cfg.language
    if not cfg.instruction:
        raise ValueError('method=language needs instruction="..."')
    if lang.backend == "offline":
        from pbrl.preferences.embedding_backend import EmbeddingBackend

        backend = EmbeddingBackend()
        meta["backend"] = "offline sentence embedding (all-MiniLM-L6-v2)"
    elif lang.backend == "chat":
        from pbrl.preferences.chat_completions import ChatCompletionsBackend

        backend = ChatCompletionsBackend(base_url=lang.base_url, model=lang.model, timeout=lang.timeout)
        meta["backend"] = f"chat completions {backend.base_url} model {backend.model}"   # never the key
    else:
        raise ValueError(f"language.backend must be 'offline' or 'chat', got {lang.backend!r}")
    meta["instruction"] = cfg.instruction
    return LanguageLearner(backend, task=cfg.task, variant=lang.variant, max_attempts=lang.max_attempts).fit(cfg.instruction)


# ----------------------------------------------------------------------------- entry point
def write_json_atomically(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    os.replace(tmp, path)


def infer(cfg: DictConfig) -> dict:
    """Run one inference (see module docstring), write ``cfg.out`` and return its content."""
    if cfg.method not in METHODS:
        raise ValueError(f"unknown method {cfg.method!r}; choose one of {METHODS}")
    torch.manual_seed(int(cfg.seed))
    meta: dict = {"task": cfg.task, "seed": int(cfg.seed)}
    t = time.perf_counter()
    run = {"demonstration": _demonstration, "pairwise": _comparisons, "group": _comparisons,
           "language": _language}[cfg.method]
    est = run(cfg, meta)
    meta["seconds"] = round(time.perf_counter() - t, 3)
    meta["estimator"] = est.method
    meta["num_queries"] = est.num_queries
    if cfg.scenario:
        from pbrl.preferences.metrics import cosine_similarity

        sc = _scenario(meta.get("task", cfg.task), cfg.scenario)
        meta["scenario"] = {"key": sc.key, "expert_weights": sc.expert_weights.tolist(),
                            "cosine_similarity": float(cosine_similarity(est.weights, sc.expert_weights))}
    objectives = list(est.objectives) if est.objectives is not None else None
    payload = {
        "method": cfg.method,
        "objectives": objectives,
        "w": est.weights.tolist(),
        "weights": dict(zip(objectives, est.weights.tolist())) if objectives else None,
        "uncertainty": None if est.std is None else {"std": est.std.tolist(),
                                                     "kind": "std over Adam starts" if cfg.method == "demonstration"
                                                     else "posterior std"},
        "metadata": meta,
    }
    out = Path(cfg.out)
    write_json_atomically(out, payload)
    payload["written_to"] = str(out)
    return payload
