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
* ``pairwise`` / ``group``: people's labels from a labels file on the episodes of a recorded
  dataset (``dataset=episodes.mcap labels=labels.json``, :mod:`pbrl.preferences.labels_file`: no
  policy, no env, only the dataset's episode summaries are read), one estimate per labeller plus
  the pooled one; or the simulated user of ``scenario`` labels queries whose trajectories are
  episodes of the policy (``comparisons.rollouts=env``) or synthetic sub-reward vectors
  (``synthetic``, :mod:`pbrl.preferences.synthetic`).
* ``language``: ``instruction`` through the paper's prompt template, answered by the offline
  sentence-embedding backend or any OpenAI-compatible endpoint (``language.backend=chat``).

Without ``checkpoint`` the policy is randomly initialised (``random_policy`` config); the JSON says
so. The JSON holds ``w``, ``weights`` (by objective name), ``uncertainty``, ``method`` and
``metadata`` (checkpoint hash, data, scenario and cosine similarity to its expert weights, timings).

Input errors (a labels file that does not fit its dataset, an existing ``out`` without
``overwrite=true``, a ``.pt`` file that holds more than tensors) are found before any work
(:func:`check_infer_inputs`, :class:`InferInputError`); nothing is written. The ``pbrl infer`` command
(:mod:`pbrl.commands.infer`) reports them as one line.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from pathlib import Path

import numpy as np
import torch

from pbrl.configs import to_plain
from pbrl.preferences.estimate import WeightEstimate

METHODS = ("demonstration", "pairwise", "group", "language")
log = logging.getLogger(__name__)


class InferInputError(ValueError):
    """Bad input to an inference found before any work (``pbrl infer`` prints it as one line, exit status 2)."""


# ----------------------------------------------------------------------------- the policy
class Policy:
    """The frozen policy and its env for rollouts: from a checkpoint, or randomly initialised.

    ``lazy``: build a random policy with the first rollout env rather than from a probe env."""

    def __init__(self, cfg: dict, *, lazy: bool = False):
        cfg = to_plain(cfg)
        self.checkpoint = cfg["checkpoint"]
        if cfg["checkpoint"]:
            from pbrl.training.checkpoint import load_policy

            bundle = load_policy(cfg["checkpoint"])
            if cfg["task"] and bundle.task != cfg["task"]:
                raise ValueError(
                    f"checkpoint {cfg['checkpoint']} is a {bundle.task!r} policy, but task={cfg['task']!r}"
                )
            self.actor_critic, self.task, self.objectives = bundle.actor_critic, bundle.task, tuple(bundle.objectives)
            self.bundle = bundle
            # one env per rollout (the runner's episodes are one per call): a grid-trained checkpoint's
            # training batch of envs would roll out all of them for each episode
            self._make_env = lambda **over: bundle.make_env(**{"num_envs": 1, **over})
            #: envs one process can step together: the grid backend batches, a SAPIEN CPU env is one scene
            self.max_batch = 64 if (bundle.config["env"].get("backend") or "sapien") == "grid" else 1
            self.metadata = {
                "policy": "checkpoint",
                "checkpoint": str(bundle.path),
                "sha256": bundle.sha256,
                "step": bundle.step,
            }
        else:
            self.task = cfg["task"]
            self._env_cfg = {**to_plain(cfg["random_policy"]["env"]), "task": cfg["task"]}
            self._model_cfg = to_plain(cfg["random_policy"]["model"])
            self._seed = int(cfg["seed"])
            self.actor_critic = None  # built on the first env (its specs give the sizes)
            self.bundle = None
            self._make_env = self._random_policy_env
            self.max_batch = 1
            self.metadata = {
                "policy": "random-init (no checkpoint: weights are NOT a trained policy's)",
                "model": self._model_cfg,
            }
            if not lazy:
                self._random_policy_env().close()

    def _random_policy_env(self, **over):
        from pbrl.envs.torchrl_env import make_env
        from pbrl.training.env_factory import untrained_policy, with_recurrent_state

        env = make_env({**self._env_cfg, **over, "reward_weights": {"mode": "none"}})
        if self.actor_critic is None:
            self.objectives = tuple(env.objectives)
            env, self.actor_critic = untrained_policy(env, self._model_cfg, len(self.objectives), seed=self._seed)
            return env
        return with_recurrent_state(env, self.actor_critic.recurrent_state_primer())

    def runner(self, max_steps: int, policy=None, num_envs: int = 1):
        """An EpisodeRunner with sampled actions and trajectories, w fixed per episode; ``num_envs`` > 1
        (at most :attr:`max_batch`) rolls out that many prompts at once (``run_each``)."""
        from pbrl.evaluation.rollout import EpisodeRunner

        env = self._make_env(
            reward_weights={"mode": "none"}, max_steps=int(max_steps), num_envs=min(int(num_envs), self.max_batch)
        )
        return EpisodeRunner(
            env,
            policy or self.actor_critic.get_policy_operator(),
            self.objectives,
            deterministic=False,
            keep_trajectory=True,
        )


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
            data = _load_pt_safely(f)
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


def _load_pt_safely(f: Path):
    """``torch.load(weights_only=True)``: tensors and TensorDicts only, no code from the file runs."""
    import pickle

    import tensordict._reductions  # noqa: F401  (allowlists the TensorDict classes for weights_only)

    try:
        return torch.load(f, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        detail = next((ln.strip() for ln in str(e).splitlines() if "Unsupported global" in ln), "")
        detail = detail.split(" was not an allowed global")[0].replace("WeightsUnpickler error: ", "")
        detail = detail or "not loadable with weights_only=True"
        raise InferInputError(
            f"{f} holds more than tensors and TensorDicts ({detail}), so it is not loaded: a "
            "pickle can run code. Record demonstrations to MCAP (pbrl record) or torch.save "
            "TensorDicts of episodes"
        ) from None


def _check_pt(f: Path) -> None:
    """Refuse a ``.pt`` file that references anything but tensors and TensorDicts, without unpickling it."""
    import tensordict._reductions  # noqa: F401  (allowlists the TensorDict classes)
    from torch.serialization import get_unsafe_globals_in_checkpoint

    if not f.is_file():
        return  # load_demonstrations reports it
    try:
        unsafe = get_unsafe_globals_in_checkpoint(f)
    except Exception:  # noqa: BLE001 - not a zip checkpoint: the weights_only load decides
        unsafe = []
    if unsafe:
        raise InferInputError(
            f"{f} holds more than tensors and TensorDicts ({', '.join(unsafe[:3])}), so it is not "
            "loaded: a pickle can run code. Record demonstrations to MCAP (pbrl record) or "
            "torch.save TensorDicts of episodes"
        )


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

    u = cfg["user"]
    return SimulatedUser(
        scenario.expert_weights,
        rationality=u["rationality"],
        skip_margin=u["skip_margin"],
        alpha=u["alpha"],
        objectives=scenario.objectives,
        seed=int(cfg["seed"]),
    )


UNITS = ("auto", "policy", "raw")


def _units_mode(mode: str, algo: dict | None) -> tuple[str, str]:
    """``comparisons.units`` resolved for the run whose ``algo`` config is given (None: no trained
    policy): (``policy`` or ``raw``, how it reads in ``meta["units"]["mode"]``). ``auto`` is ``policy``
    where the run's objectives have fixed units and ``raw`` where they have none (its advantage columns
    normalised: :func:`pbrl.training.ppo.fixed_units`), as ``pbrl serve`` reads every checkpoint."""
    from pbrl.training.ppo import fixed_units

    if algo is None:
        return "raw", "raw" if mode == "raw" else "raw (no checkpoint: no training reward)"
    if mode != "auto":
        return mode, mode
    if fixed_units(algo):
        return "policy", "policy (auto)"
    return "raw", "raw (auto: algo.objective_advantage_norm, no fixed units)"


def _objective_units(cfg, objectives, meta, algo: dict | None = None, frames: int = 0) -> np.ndarray:
    """(K,) multipliers of the summed sub-rewards that the simulated user and the learner compare
    (``comparisons.units``, resolved by :func:`_units_mode`): with ``policy``, the training-reward
    units of the run whose ``algo`` config and ``frames`` are given
    (:func:`pbrl.training.ppo.objective_units`: w* and the inferred w weigh the objectives as a prompt
    does); ones for ``raw`` or without a trained policy (``algo`` None). Recorded in ``meta["units"]``."""
    from pbrl.training.ppo import objective_units

    units = np.ones(len(objectives))
    mode, shown = _units_mode(cfg["comparisons"]["units"], algo)
    if mode == "policy":
        units = objective_units(algo, objectives, frames).numpy().astype(np.float64)
    meta["units"] = {"mode": shown, "multipliers": dict(zip(objectives, units.tolist()))}
    return units


# ----------------------------------------------------------------------------- methods
def _demonstration(cfg, meta) -> WeightEstimate:
    from pbrl.preferences.demonstration import DemonstrationLearner, NoisyPolicy, PolicyDemonstrator

    policy = Policy(cfg)
    meta.update(policy.metadata)
    d = cfg["demonstration"]
    if cfg["demonstrations"]:
        demos = load_demonstrations(cfg["demonstrations"], task=policy.task, objectives=policy.objectives)
        meta["data"] = str(cfg["demonstrations"])
    else:
        sc = _scenario(policy.task, cfg["scenario"])
        noisy = NoisyPolicy(
            policy.actor_critic.get_policy_operator(),
            policy.actor_critic.config["resolved"]["num_actions"],
            cfg["user"]["action_noise"],
            seed=int(cfg["seed"]),
        )
        hook = PolicyDemonstrator(policy.runner(d["episode_steps"], noisy), seed=int(cfg["seed"]))
        demos = [_user(cfg, sc).demonstrate(hook) for _ in range(int(d["num_demonstrations"]))]
        meta["data"] = (
            f"simulated user {sc.key!r}: {d['num_demonstrations']} rollout(s) of the policy at its expert "
            f"weights, action noise {cfg['user']['action_noise']}"
        )
    learner = DemonstrationLearner(
        policy.actor_critic,
        num_starts=d["num_starts"],
        max_steps=d["max_steps"],
        lr=d["lr"],
        objectives=policy.objectives,
        seed=int(cfg["seed"]),
    )
    return learner.fit(demos)


def _comparison_learner(cfg):
    """The pairwise / group learner of ``cfg['comparisons']`` (estimator, likelihood, skips, particles)."""
    from pbrl.preferences.group import GroupComparisonLearner
    from pbrl.preferences.pairwise import PairwiseLearner

    c = cfg["comparisons"]
    kw = dict(
        estimator=c["estimator"],
        rationality=cfg["user"]["rationality"],
        num_particles=int(c["num_particles"]),
        prior_concentration=float(c["prior_concentration"]),
        seed=int(cfg["seed"]),
    )
    if cfg["method"] == "pairwise":
        return PairwiseLearner(**kw)
    return GroupComparisonLearner(
        alpha=cfg["user"]["alpha"],
        delta=c["delta"],
        likelihood=c["likelihood"],
        informative_skips=c["informative_skips"],
        **kw,
    )


def _check_comparison_options(cfg) -> None:
    c = cfg["comparisons"]
    from pbrl.preferences.pairwise import ESTIMATORS

    if c["estimator"] not in ESTIMATORS:
        raise InferInputError(f"comparisons.estimator={c['estimator']} is not one of {'|'.join(ESTIMATORS)}")
    if c["units"] not in UNITS:
        raise InferInputError(f"comparisons.units={c['units']} is not one of {'|'.join(UNITS)}")
    if c["units"] == "policy" and cfg["checkpoint"]:  # a run without fixed units: refused before any episode
        # (auto reads it in raw units instead)
        from pbrl.training.checkpoint import load_checkpoint
        from pbrl.training.ppo import require_fixed_units

        try:
            require_fixed_units(load_checkpoint(cfg["checkpoint"], mmap=True).get("config", {}).get("algo") or {})
        except ValueError as e:
            raise InferInputError(f"checkpoint {cfg['checkpoint']}: {e}") from None
    for key, low in (("num_candidates", 1), ("recombine", 0), ("top_pairs", 0)):
        if key in c and int(c[key]) < low:
            raise InferInputError(f"comparisons.{key} must be >= {low}, got {c[key]}")
    try:
        _comparison_learner(cfg)
    except ValueError as e:
        raise InferInputError(str(e)) from None


class _LabelledData:
    """``dataset=`` + ``labels=``: the labels file checked against the dataset, before any fit."""

    def __init__(self, cfg):
        from pbrl.preferences.labels_file import (
            DatasetEpisodes,
            LabelsFileError,
            comparisons_from_labels,
            read_labels_file,
        )

        if not cfg["dataset"] or not cfg["labels"]:
            raise InferInputError(
                f"dataset= and labels= go together (got dataset={cfg['dataset']}, labels={cfg['labels']})"
            )
        try:
            self.labels = read_labels_file(cfg["labels"])
            self.dataset = DatasetEpisodes.read(cfg["dataset"])
            for w in self.dataset.warnings:
                log.warning("%s", w)
            units = self._units(cfg)
            self.pooled = _in_units(comparisons_from_labels(self.labels, self.dataset, cfg["method"]), units)
            labellers = self.labels.labellers
            self.by_labeller = (
                {
                    name: _in_units(
                        comparisons_from_labels(self.labels, self.dataset, cfg["method"], labeller=name), units
                    )
                    for name in labellers
                }
                if len(labellers) > 1
                else {}
            )
            #: the episodes in the learner's units, for suggested next queries (the labels file's
            #: fingerprint is of the raw sums, checked above on ``dataset``)
            self.dataset_in_units = dataclasses.replace(
                self.dataset, sub_rewards={key: r * units for key, r in self.dataset.sub_rewards.items()}
            )
        except LabelsFileError as e:
            raise InferInputError(str(e)) from None
        if cfg["task"] and self.dataset.task != cfg["task"]:
            raise InferInputError(
                f"dataset {cfg['dataset']} records task {self.dataset.task!r} but task={cfg['task']} "
                f"(pass task={self.dataset.task})"
            )
        if self.pooled.num_labelled == 0 and not (
            cfg["method"] == "group" and _comparison_learner(cfg).informative_skips
        ):
            raise InferInputError(
                f"{cfg['labels']}: all {len(self.pooled)} queries are skipped: no label to learn from with this estimator"
            )

    def _units(self, cfg) -> np.ndarray:
        """The learner reads the episodes in ``checkpoint``'s training-reward units (``units=policy``, or
        ``auto`` where it has fixed units), so that w is a prompt of that policy; raw sums without a
        checkpoint. Only the checkpoint's config and counters are read (no policy is built)."""
        self.units_meta: dict = {}
        algo, frames = None, 0
        if cfg["checkpoint"] and cfg["comparisons"]["units"] != "raw":
            from pbrl.training.checkpoint import load_checkpoint

            state = load_checkpoint(cfg["checkpoint"], mmap=True)
            task = (state.get("config", {}).get("env") or {}).get("task")
            if task != self.dataset.task:
                raise InferInputError(
                    f"checkpoint {cfg['checkpoint']}: a {task!r} policy, but the dataset records task "
                    f"{self.dataset.task!r}"
                )
            algo, frames = state["config"].get("algo") or {}, int(state["counters"].get("frames", 0))
        try:
            return _objective_units(cfg, self.dataset.objectives, self.units_meta, algo, frames)
        except ValueError as e:
            raise InferInputError(f"checkpoint {cfg['checkpoint']}: {e}") from None


def _in_units(comparisons, units: np.ndarray):
    """A comparison set with both sides' sub-reward sums multiplied by ``units`` (K,)."""
    return dataclasses.replace(
        comparisons,
        sub_rewards_first=comparisons.sub_rewards_first * units,
        sub_rewards_second=comparisons.sub_rewards_second * units,
    )


def _from_labels(cfg, meta, data: _LabelledData) -> WeightEstimate:
    """One estimate from all labels (returned) and, for several labellers, one per labeller (in meta)."""
    learner = _comparison_learner(cfg)
    ds, lab = data.dataset, data.labels
    meta.update(data.units_meta)
    meta.update(
        data=f"labels {cfg['labels']} on the episodes of dataset {cfg['dataset']}",
        dataset={
            "path": str(cfg["dataset"]),
            "files": [str(f) for f in ds.files],
            "task": ds.task,
            "objectives": list(ds.objectives),
            "episodes": ds.info["episodes"],
            "warnings": ds.warnings,
            **{k: v for k, v in ds.info.items() if k in ("policy", "checkpoint")},
        },
        labels={
            "path": str(cfg["labels"]),
            "queries": len(lab.queries),
            "labelled": int(data.pooled.num_labelled),
            "skipped": len(lab.queries) - int(data.pooled.num_labelled),
            "group_size": lab.group_size,
            "labellers": [name for name in lab.labellers],
        },
    )
    if cfg["method"] == "group":
        meta["group_size"] = lab.group_size
    if data.by_labeller:
        per = {}
        for name, d in data.by_labeller.items():
            key = name if name is not None else "(no labeller)"
            try:
                est = learner.fit(d)
            except ValueError as e:  # e.g. every query of this labeller skipped (estimator=mle)
                per[key] = {"w": None, "error": str(e), "num_queries": len(d)}
                continue
            per[key] = {
                "w": est.weights.tolist(),
                "weights": est.as_dict(),
                "std": None if est.std is None else est.std.tolist(),
                "num_queries": len(d),
                "num_labelled": int(d.num_labelled),
            }
        meta["labellers"] = per
    meta["labelled"] = int(data.pooled.num_labelled)
    if int(cfg["suggest"]) > 0:
        from pbrl.preferences.dataset_queries import suggest_queries

        meta["suggested_queries"] = suggest_queries(
            data.dataset_in_units, lab, cfg["method"], num=int(cfg["suggest"]), learner=learner, seed=int(cfg["seed"])
        )
    return learner.fit(data.pooled)


def _comparisons(cfg, meta, labelled: _LabelledData | None = None) -> WeightEstimate:
    from pbrl.preferences.sessions import run_group_session, run_pairwise_session

    if labelled is not None:
        return _from_labels(cfg, meta, labelled)
    c = cfg["comparisons"]
    if c["rollouts"] == "env":
        from pbrl.preferences.policy_rollouts import PolicyRollouts

        policy = Policy(cfg, lazy=True)
        meta.update(policy.metadata)
        shared = bool(c["shared_start"])
        batch = int(c["pool_size"]) if c["pool_size"] else 1  # a pool is rolled out in batches where the env can
        if shared:  # one start's trajectories in one batch: a pair (or the active pairwise pool of 16)
            batch = 16 if (c["active"] and cfg["method"] == "pairwise") else 2
        elif c["active"] and not c["pool_size"]:  # an active round's candidates in one batch
            batch = 16 if cfg["method"] == "pairwise" else 2 * int(c["group_size"]) * int(c["num_candidates"])
        runner = policy.runner(c["episode_steps"], num_envs=batch)
        task, objectives, b = policy.task, policy.objectives, policy.bundle
        trained = {} if b is None else {"algo": b.config.get("algo") or {}, "frames": b.step}
        rollout = PolicyRollouts(
            runner,
            seed=int(cfg["seed"]),
            pool_size=c["pool_size"],
            shared_start=shared,
            units=_objective_units(cfg, objectives, meta, **trained),
        )
        meta["trajectories"] = (
            f"episodes of the policy ({c['episode_steps']} steps max)"
            + (f", nearest of a pool of {c['pool_size']}" if c["pool_size"] else ", one per query weight")
            + (", the two sides of each pair from one start" if shared else "")
        )
    elif c["rollouts"] == "synthetic":
        from pbrl.preferences.synthetic import fleenav_model, objectnav_model

        model = {"objectnav": objectnav_model, "fleenav": fleenav_model}[cfg["task"]]()
        task, objectives = cfg["task"], model.objectives
        _objective_units(cfg, objectives, meta)
        rng = np.random.default_rng(int(cfg["seed"]))
        rollout = lambda w: model.sample(w, rng)  # noqa: E731
        meta["trajectories"] = "synthetic sub-reward vectors (pbrl/preferences/synthetic.py), not policy rollouts"
    else:
        raise ValueError(f"comparisons.rollouts must be 'env' or 'synthetic', got {c['rollouts']!r}")
    sc = _scenario(task, cfg["scenario"])
    if tuple(sc.objectives) != tuple(objectives):
        raise ValueError(f"scenario objectives {sc.objectives} differ from the policy's {objectives}")
    user = _user(cfg, sc)
    learner = _comparison_learner(cfg)
    if cfg["method"] == "pairwise":
        session = run_pairwise_session(
            learner,
            rollout,
            user,
            int(c["num_queries"]),
            active=c["active"],
            seed=int(cfg["seed"]),
            objectives=tuple(objectives),
        )
    else:
        session = run_group_session(
            learner,
            rollout,
            user,
            int(c["num_queries"]),
            int(c["group_size"]),
            active=c["active"],
            num_candidates=int(c["num_candidates"]),
            recombine=int(c["recombine"]),
            carry_over=bool(c["carry_over"]),
            top_pairs=int(c["top_pairs"]),
            seed=int(cfg["seed"]),
            objectives=tuple(objectives),
        )
        meta["group_size"] = int(c["group_size"])
    if int(c["num_queries"]) not in session.estimates:
        raise ValueError(f"all {c['num_queries']} queries were skipped by the simulated user: no label to learn from")
    meta["labelled"] = int(session.data.num_labelled)
    return session.estimates[int(c["num_queries"])]


def _language(cfg, meta) -> WeightEstimate:
    from pbrl.preferences.language import LanguageLearner

    lang = cfg["language"]
    if not cfg["instruction"]:
        raise ValueError('method=language needs instruction="..."')
    if lang["backend"] == "offline":
        from pbrl.preferences.embedding_backend import EmbeddingBackend

        backend = EmbeddingBackend()
        meta["backend"] = "offline sentence embedding (all-MiniLM-L6-v2)"
    elif lang["backend"] == "chat":
        from pbrl.preferences.chat_completions import ChatCompletionsBackend

        backend = ChatCompletionsBackend(base_url=lang["base_url"], model=lang["model"], timeout=lang["timeout"])
        meta["backend"] = f"chat completions {backend.base_url} model {backend.model}"  # never the key
    else:
        raise ValueError(f"language.backend must be 'offline' or 'chat', got {lang['backend']!r}")
    meta["instruction"] = cfg["instruction"]
    return LanguageLearner(backend, task=cfg["task"], variant=lang["variant"], max_attempts=lang["max_attempts"]).fit(
        cfg["instruction"]
    )


# ----------------------------------------------------------------------------- entry point
def write_json_atomically(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    os.replace(tmp, path)


def check_infer_inputs(cfg: dict) -> _LabelledData | None:
    """What can be checked before any work: the method, the output path, the comparison options,
    labels vs dataset (:class:`InferInputError` / ``ValueError``; nothing is written). Returns the
    labelled data of ``dataset=`` + ``labels=`` (None without them)."""
    cfg = to_plain(cfg)
    if cfg["method"] not in METHODS:
        raise ValueError(f"unknown method {cfg['method']!r}; choose one of {METHODS}")
    out = Path(cfg["out"])
    if out.exists() and not cfg["overwrite"]:
        raise InferInputError(f"{out} exists; pass overwrite=true to replace it, or choose another out=")
    if out.is_dir():
        raise InferInputError(f"out={out} is a directory; give a .json file path")
    if cfg["method"] in ("pairwise", "group"):
        _check_comparison_options(cfg)
        if int(cfg["suggest"]) < 0 or (int(cfg["suggest"]) > 0 and not cfg["labels"]):
            raise InferInputError(
                f"suggest={cfg['suggest']}: suggestions of next queries need dataset= and labels= and a count ≥ 0"
            )
        if cfg["dataset"] or cfg["labels"]:
            data = _LabelledData(cfg)
            if cfg["scenario"]:
                try:
                    _scenario(data.dataset.task, cfg["scenario"])
                except ValueError as e:
                    raise InferInputError(str(e)) from None
            return data
    elif cfg["dataset"] or cfg["labels"]:
        raise InferInputError(f"dataset= and labels= are for method=pairwise|group, not method={cfg['method']}")
    if cfg["method"] == "demonstration" and cfg["demonstrations"]:
        p = Path(cfg["demonstrations"])
        for f in sorted(p.glob("*.pt")) if p.is_dir() else [p] if p.suffix == ".pt" else []:
            _check_pt(f)
    simulated_user = cfg["method"] in ("pairwise", "group") or (
        cfg["method"] == "demonstration" and not cfg["demonstrations"]
    )
    if simulated_user:  # a simulated user labels or demonstrates: its scenario, before any episode is rolled out
        _scenario(cfg["task"], cfg["scenario"])
    return None


def run_infer(cfg: dict) -> dict:
    """Run one inference (see module docstring) on a config with the keys of ``pbrl/configs/infer.yaml``,
    write ``out`` and return its content. Input errors raise :class:`InferInputError` before any work."""
    cfg = to_plain(cfg)
    labelled = check_infer_inputs(cfg)
    torch.manual_seed(int(cfg["seed"]))
    meta: dict = {"task": cfg["task"] if labelled is None else labelled.dataset.task, "seed": int(cfg["seed"])}
    t = time.perf_counter()
    if cfg["method"] in ("pairwise", "group"):
        est = _comparisons(cfg, meta, labelled)
    else:
        est = {"demonstration": _demonstration, "language": _language}[cfg["method"]](cfg, meta)
    meta["seconds"] = round(time.perf_counter() - t, 3)
    meta["estimator"] = est.method
    meta["num_queries"] = est.num_queries
    if cfg["scenario"]:
        from pbrl.preferences.metrics import cosine_similarity

        sc = _scenario(meta.get("task", cfg["task"]), cfg["scenario"])
        meta["scenario"] = {
            "key": sc.key,
            "expert_weights": sc.expert_weights.tolist(),
            "cosine_similarity": float(cosine_similarity(est.weights, sc.expert_weights)),
        }
    objectives = list(est.objectives) if est.objectives is not None else None
    payload = {
        "method": cfg["method"],
        "objectives": objectives,
        "w": est.weights.tolist(),
        "weights": est.as_dict() if objectives else None,
        "uncertainty": None
        if est.std is None
        else {
            "std": est.std.tolist(),
            "kind": "std over Adam starts" if cfg["method"] == "demonstration" else "posterior std",
        },
        "metadata": meta,
    }
    for key in ("labellers", "suggested_queries"):
        if key in meta:
            payload[key] = meta.pop(key)
    out = Path(cfg["out"])
    write_json_atomically(out, payload)
    payload["written_to"] = str(out)
    return payload
