"""Multi-objective PPO (paper Sec. 3.2): one recurrent policy trained over random reward weights.

Each episode draws ``w`` on the simplex (``RewardWeightTransform``); the policy sees ``w`` and is
trained on the scalar reward ``w·sub_rewards + task_reward``, so that at test time the person's
``w`` prompts its behaviour. The loop reads top to bottom:

1. config → run dir, seeds, (resume) checkpoint;
2. the actor-critic (from the env's specs) and TorchRL's ``ClipPPOLoss`` + ``GAE``;
3. a TorchRL ``Collector`` over a ``ParallelEnv`` of env processes (or one batched GPU env);
4. per update: collect ``[envs, T]`` sequences → the training reward (task reward + w·(scales ⊙
   sub_rewards), times ``reward_scale``) → GAE → advantages normalised over the whole batch →
   epochs × minibatches of the clipped PPO loss with the GRU in recurrent mode → all-reduce
   gradients across ranks (DD-PPO) → clip → Adam step;
5. log per-objective returns and metrics, checkpoint every N frames and at exit.
"""

from __future__ import annotations

import functools
import json
import math
import signal
import time
import warnings
from collections import deque
from pathlib import Path

import torch
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from pbrl.envs.tasks import ALL_EPISODE_METRICS
from pbrl.envs.torchrl_env import make_env
from pbrl.modules.actor_critic import make_actor_critic
from pbrl.training.checkpoint import (
    LAST,
    CheckpointError,
    check_compatible,
    load_checkpoint,
    save_checkpoint,
    seed_rngs,
    set_rng_state,
    software_versions,
)
from pbrl.training.config import apply_baseline, check_stop_when, check_train_config, episode_metric_names, to_plain
from pbrl.training.distillation import PromptTeachers
from pbrl.training.distributed import DistributedContext
from pbrl.training.env_factory import make_policy_env, objective_names
from pbrl.training.run_logger import RunLogger


def train(cfg) -> dict:
    """Train from a composed config (see ``pbrl/configs/train.yaml``); returns a summary dict."""
    c = to_plain(cfg)
    check_train_config(c)
    if c.get("torch_threads"):
        torch.set_num_threads(int(c["torch_threads"]))
    # The update may use more threads than collection: the in-process envs are idle while it runs. Another
    # thread count trains other (reproducible) bits: large sigmoid/tanh ops round per chunk (docs/training.md).
    collect_threads = torch.get_num_threads()
    update_threads = int(c.get("update_threads") or collect_threads)
    a, col = c["algo"], c["collector"]
    device = torch.device(
        "cuda"
        if (c["device"] == "auto" and torch.cuda.is_available())
        else ("cpu" if c["device"] == "auto" else c["device"])
    )
    ctx = DistributedContext.from_environment(device)
    if device.type == "cuda" and ctx.enabled:
        device = torch.device("cuda", ctx.local_rank)
    run_dir = Path(c["run_dir"])
    ckpt_path = run_dir / "checkpoints" / LAST

    # -- 1. resume or start fresh (an existing checkpoint is never overwritten without resume=true)
    state = None
    if ckpt_path.exists():
        if not c["resume"]:
            raise SystemExit(
                f"pbrl train: {run_dir} already holds a checkpoint; pass resume=true to continue it, "
                "or choose another name/run_dir"
            )
        state = load_checkpoint(ckpt_path)
    counters = dict(state["counters"]) if state else {"frames": 0, "updates": 0, "episodes": 0}
    finished = counters["frames"] >= int(col["total_frames"]) or counters.get("stopped", 0)
    if state and finished:  # resuming a finished (or early-stopped) run: nothing to do
        summary = {
            "run_dir": str(run_dir),
            "checkpoint": str(ckpt_path),
            "interrupted": False,
            **counters,
            "objectives": state["extra"].get("objectives"),
            "world_size": ctx.world_size,
            "already_done": True,
        }
        _write_summary(run_dir, summary, ctx)
        ctx.close()
        return summary
    init = None
    if state is None and c.get("init_from"):  # read (and refused) before anything is written
        if not Path(str(c["init_from"])).is_file():
            raise FileNotFoundError(f"init_from: no checkpoint at {c['init_from']}")
        init = load_checkpoint(c["init_from"])
    seed_rngs(int(c["seed"]) + 1000 * ctx.rank + counters["updates"])

    # -- 2. model and loss (sizes from the env's specs; baselines fix w and drop the weight input)
    probe = make_env({**c["env"], "num_envs": 1})
    objectives = objective_names(probe)
    stop_when = col.get("stop_when")
    check_stop_when(stop_when, episode_metric_names(c["env"].get("task"), objectives))
    c = apply_baseline(c, len(objectives))
    model = make_actor_critic(c["model"], probe.observation_spec, probe.action_spec)
    if state:
        check_compatible(state, model, task=c["env"]["task"])
        model.load_state_dict(state["model"])
    elif init:  # fine-tuning: the weights only; optimizer, counters and RNG start fresh
        check_compatible(init, model, task=c["env"]["task"])
        model.load_state_dict(init["model"])
    model.to(device)
    ctx.broadcast_parameters(model)
    policy, value = model.get_policy_operator(), model.get_value_operator()
    adv_norm = advantage_normalization(a["normalize_advantage"])
    # The loss sees the heads only: each minibatch runs the shared trunk (encoders + GRU) once and both
    # heads read its output, instead of the actor and the critic each running the whole trunk.
    trunk, policy_head = model.trunk, model.get_policy_head()
    loss_module = ClipPPOLoss(
        policy_head,
        model.get_value_head(),
        clip_epsilon=a["clip_epsilon"],
        entropy_coeff=a["entropy_coef"],
        critic_coeff=a["value_coef"],
        loss_critic_type=a["value_loss"],
        clip_value=a["clip_value"] if a["clip_value"] not in (True, False) else bool(a["clip_value"]),
        normalize_advantage=adv_norm == "minibatch",
    )
    scales = objective_scales(a["objective_scales"], objectives, device)
    gains = objective_scales(a["objective_advantage_gains"], objectives, device, key="objective_advantage_gains")
    per_objective = model.config["resolved"]["value_outputs"] > 1
    gae = (ObjectiveGAE if per_objective else GAE)(
        gamma=a["gamma"], lmbda=a["lmbda"], value_network=value, shifted=True
    )
    # per-prompt distillation (algo.teachers; none by default): loaded and checked before anything is written
    n_envs = int(col["num_workers"]) * int(c["env"].get("num_envs", 1))
    teachers = PromptTeachers(a, objectives, c["env"]["task"], probe, n_envs, device)
    probe.close()
    params = [p for p in model.parameters() if p.requires_grad]
    optim = torch.optim.Adam(params, lr=a["lr"])
    if state:
        if state["optimizer"] is not None:
            optim.load_state_dict(state["optimizer"])
        if state.get("rng") and ctx.world_size == state["extra"].get("world_size", 1):
            set_rng_state(state["rng"])

    # -- 3. collector: T steps from every env per batch, as [envs, T] sequences
    n_workers = int(col["num_workers"])
    env_fn = functools.partial(make_policy_env, c["env"], model.recurrent_state_primer())
    env = ParallelEnv(n_workers, env_fn, mp_start_method="spawn") if n_workers > 1 else env_fn()
    base_len = int(a["rollout_length"])
    collector = Collector(env, policy, frames_per_batch=n_envs * base_len, total_frames=-1, device=device)
    collector.set_seed(int(c["seed"]) + 7919 * ctx.rank + counters["frames"])
    batches = iter(collector)

    total = int(col["total_frames"])
    run_dir.mkdir(parents=True, exist_ok=True)
    if ctx.is_main:
        (run_dir / "config.json").write_text(json.dumps(c, indent=1, default=str))
    logger = RunLogger(
        run_dir,
        c,
        total_frames=total,
        start_frames=counters["frames"],
        enabled=ctx.is_main,
        use_wandb=c["logging"]["wandb"],
        wandb_project=c["logging"]["wandb_project"],
        jsonl=c["logging"]["jsonl"],
        progress=c["logging"]["progress"],
    )
    window = EpisodeWindow(objectives, int(c["logging"]["episode_window"]), n_envs)
    software = software_versions()  # in each checkpoint too: pbrl eval says when it runs under others

    def checkpoint() -> Path | None:
        if not ctx.is_main:
            return None
        return save_checkpoint(
            ckpt_path,
            model=model,
            optimizer=optim,
            counters=counters,
            config=c,
            extra={"world_size": ctx.world_size, "objectives": objectives, "software": software},
        )

    previous_sigterm = _raise_on_sigterm()
    interrupted = False
    stopped = None
    last_saved = counters["frames"]
    try:
        # -- 4. the loop
        while counters["frames"] < total:
            t0 = time.perf_counter()
            m = rollout_length(counters["frames"], base_len, a["rollout_schedule"]) // base_len
            data = torch.cat([next(batches).reshape(n_envs, base_len) for _ in range(m)], dim=-1)
            data.refine_names(None, "time")  # GAE and the recurrent loss read time from the last dim
            t_collect = time.perf_counter() - t0
            window.add(data)
            if float(a["relabel_fraction"]) > 0:
                relabel_prompts(data, float(a["relabel_fraction"]))
            if bool(a["time_limit_terminal"]):
                end_returns_at_time_limit(data)
            # the objectives' share of the reward may ramp up (algo.objective_scale_schedule): the task first
            s_factor = schedule_factor(counters["frames"], a["objective_scale_schedule"])
            s_now = scales * s_factor
            if per_objective:  # GAE runs on the 1 + K reward columns; the advantages are then combined by w
                data.set(("next", "reward"), objective_rewards(data, s_now, float(a["reward_scale"]), a["gamma"]))
            else:
                data.set(("next", "reward"), training_reward(data, s_now, float(a["reward_scale"]), a["gamma"]))

            progress = counters["frames"] / total
            if a["lr_schedule"] == "linear":
                for group in optim.param_groups:
                    group["lr"] = a["lr"] * max(0.0, 1.0 - progress)
            if a["entropy_coef_schedule"]:  # piecewise linear in frames, e.g. high while the objectives ramp in
                loss_module.entropy_coeff.fill_(schedule_factor(counters["frames"], a["entropy_coef_schedule"]))
            elif a["entropy_coef_final"] is not None:  # linear from entropy_coef to entropy_coef_final
                coef = a["entropy_coef"] + (a["entropy_coef_final"] - a["entropy_coef"]) * min(progress, 1.0)
                loss_module.entropy_coeff.fill_(coef)
            losses, taught = [], []
            torch.set_num_threads(update_threads)
            with set_recurrent_mode(True):
                with torch.no_grad():
                    gae(data)
                if per_objective:
                    data["advantage"] = combine_advantages(
                        data["advantage"],
                        data["reward_weights"],
                        bool(a["objective_advantage_norm"]),
                        rewards=data["next", "reward"],
                        # normalising cancels the scales and their schedule, so the schedule's factor and
                        # the gains weigh the normalised columns
                        objective_factor=s_factor * gains if bool(a["objective_advantage_norm"]) else 1.0,
                    )
                if adv_norm == "batch":
                    adv = data["advantage"]
                    data["advantage"] = (adv - adv.mean()) / adv.std().clamp(min=1e-8)
                elif adv_norm == "prompt":
                    data["advantage"] = normalize_per_prompt(data["advantage"], data["reward_weights"])
                if teachers:
                    teachers.annotate(data)
                    t_coef = schedule_factor(counters["frames"], a["teacher_coef_schedule"])
                for _ in range(int(a["epochs"])):
                    for idx in torch.randperm(n_envs, device=data.device).chunk(int(a["minibatches"])):
                        mb = trunk(data[idx].clone(False))
                        out = loss_module(mb)
                        loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                        if teachers:
                            kl, kl_taught = teachers.loss(mb, policy_head.get_dist(mb).logits)
                            loss = loss + t_coef * kl
                            taught.append(kl_taught)
                        optim.zero_grad(set_to_none=True)
                        loss.backward()
                        ctx.average_gradients(params)
                        grad_norm = torch.nn.utils.clip_grad_norm_(params, a["max_grad_norm"])
                        optim.step()
                        losses.append(
                            torch.stack(
                                [
                                    out["loss_objective"],
                                    out["loss_critic"],
                                    out["loss_entropy"],
                                    out["entropy"],
                                    grad_norm,
                                ]
                            ).detach()
                        )
            torch.set_num_threads(collect_threads)
            collector.update_policy_weights_()

            new_frames = int(ctx.sum(data.numel()))
            counters["frames"] += new_frames
            counters["updates"] += 1
            counters["episodes"] = window.episodes_total + state_episodes(state)
            dt = time.perf_counter() - t0
            lv = torch.stack(losses).mean(0).tolist()
            metrics = {
                "perf/fps": new_frames / dt,
                "perf/collect_fraction": t_collect / dt,
                "loss/objective": lv[0],
                "loss/critic": lv[1],
                "loss/entropy": lv[2],
                "train/entropy": lv[3],
                "train/grad_norm": lv[4],
                "train/lr": optim.param_groups[0]["lr"],
                "train/rollout_length": m * base_len,
                **window.summary(),
            }
            if teachers:  # KL(teacher ‖ policy) on the samples a teacher prioritises, and its coefficient
                metrics["loss/teacher_kl"] = float(torch.stack(taught).mean())
                metrics["train/teacher_coef"] = t_coef
            logger.log(counters["frames"], metrics, new_frames)
            # collector.stop_when: every rank stops once any rank's full window reaches the threshold
            if stop_when and ctx.sum(float(window.reached(stop_when, metrics))) > 0:
                counters["stopped"] = 1
                stopped = {"metric": stop_when["metric"], "value": metrics.get(stop_when["metric"])}
                logger.message(
                    f"pbrl train: stopped at {counters['frames']} frames: {stopped['metric']} = "
                    f"{stopped['value']:.3f} >= {float(stop_when['at_least'])} (collector.stop_when)"
                )
                break
            if counters["frames"] - last_saved >= int(c["checkpoint"]["every_frames"]):
                checkpoint()
                last_saved = counters["frames"]
    except KeyboardInterrupt:
        interrupted = True
    finally:
        torch.set_num_threads(collect_threads)
        _restore_sigterm(previous_sigterm)
        saved = checkpoint() if (c["checkpoint"]["at_exit"] and counters["updates"] > 0) else None
        collector.shutdown()
        logger.close()

    # -- 5. summary (ranks must hold identical parameters: check it, DD-PPO's invariant)
    checksum = float(sum(p.detach().double().sum() for p in model.parameters()).item())
    checksums = ctx.gather_floats(checksum)
    ctx.close()
    summary = {
        "run_dir": str(run_dir),
        "checkpoint": str(saved or ckpt_path),
        "interrupted": interrupted,
        **counters,
        "objectives": objectives,
        "world_size": ctx.world_size,
        "rank_param_checksums": checksums,
        "software": software,
        "last": window.summary(),
        "stopped_when": stopped,  # collector.stop_when's metric and value where it ended the run, else None
    }
    _write_summary(run_dir, summary, ctx)
    if interrupted:
        raise KeyboardInterrupt(f"training interrupted; checkpoint saved at {saved}")
    return summary


def advantage_normalization(value) -> str:
    """``normalize_advantage``: ``batch`` (true) over all envs and steps of an update, ``prompt`` (per
    group of prompts, :func:`normalize_per_prompt`), ``minibatch`` (TorchRL's ClipPPOLoss, per
    minibatch), or ``none`` (false)."""
    value = {True: "batch", False: "none"}.get(value, value)
    if value not in ("batch", "prompt", "minibatch", "none"):
        raise ValueError(f"algo.normalize_advantage must be true/batch, prompt, minibatch or false/none, got {value!r}")
    return value


def normalize_per_prompt(advantages: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Advantages standardised within each group of samples whose prompt ``w`` has the same largest
    objective (K groups; a group with one sample is only centred).

    With one mean and std over the whole batch, the prompts whose returns spread most (a house-heavy
    w, where every new cell pays) set the scale, and the steps of the others get a smaller step size
    than a policy trained on their prompt alone would give them. Per group, each prompt family is
    normalised as a fixed-prompt policy's batch would be. Sums by one-hot matmul: deterministic."""
    k = weights.shape[-1]
    flat = advantages.reshape(-1).to(torch.float64)
    onehot = torch.nn.functional.one_hot(weights.reshape(-1, k).argmax(-1), k).to(torch.float64)  # [M, K]
    count = onehot.sum(0)
    centred = flat - onehot @ ((flat @ onehot) / count.clamp(min=1))
    var = (centred**2 @ onehot) / (count - 1).clamp(min=1)
    std = torch.where(count > 1, var.sqrt(), torch.ones_like(var)).clamp(min=1e-8)
    return (centred / (onehot @ std)).reshape(advantages.shape).to(advantages.dtype)


def objective_scales(value, objectives, device, key: str = "objective_scales") -> torch.Tensor:
    """Per-objective multipliers of the sub-rewards in the training reward (``algo.objective_scales``):
    null = ones (the paper's w·r); a list of K numbers >= 0 (0 takes the objective out of this run's
    training reward, e.g. a time specialist that ignores safety); or ``{objective name: scale}`` (names
    of other tasks' objectives are skipped, so one preset serves ObjectNav and FleeNav; unnamed = 1).
    ``algo.objective_advantage_gains`` (the multipliers of the normalised advantage columns) is read
    the same way; ``key`` names the entry in errors."""
    k = len(objectives)
    if value is None:
        return torch.ones(k, device=device)
    if isinstance(value, dict):
        from pbrl.envs.tasks.objectives import FLEENAV_OBJECTIVES, OBJECTNAV_OBJECTIVES

        known = set(OBJECTNAV_OBJECTIVES) | set(FLEENAV_OBJECTIVES) | {"far_from_initial"} | set(objectives)
        unknown = sorted(set(value) - known)
        if unknown:
            raise ValueError(f"algo.{key} names unknown objective(s) {unknown}; known: {sorted(known)}")
        value = [value.get(name, 1.0) for name in objectives]
    numbers = [float(x) for x in value]
    if len(numbers) != k or not all(math.isfinite(x) and x >= 0 for x in numbers):
        raise ValueError(f"algo.{key} must be {k} numbers >= 0 (one per objective), got {value}")
    return torch.as_tensor(numbers, dtype=torch.float32, device=device)


def objective_units(algo: dict, objectives, frames: int) -> torch.Tensor:
    """What one unit of each sub-reward is worth, against the task reward, in a run's training reward
    after ``frames``: ``s_k · schedule factor``, so that the prompt w weighs ``w·(units ⊙ r)`` there
    (the paper's ``w·r`` in this run's units; ones for the paper presets). The anchor is the task
    reward, as large as the paper's (success +10); ``reward_scale`` multiplies the whole reward,
    which leaves the best policy unchanged, so it is an optimiser setting, not part of the units.
    Comparison learners read trajectories in these units (``comparisons.units=policy``), so an
    inferred w is a prompt of this policy. A run that normalises its advantage columns
    (``objective_advantage_norm``) has no fixed units: refused (:func:`require_fixed_units`)."""
    require_fixed_units(algo)
    factor = schedule_factor(int(frames), algo.get("objective_scale_schedule") or [])
    return factor * objective_scales(algo.get("objective_scales"), objectives, "cpu")


def fixed_units(algo: dict) -> bool:
    """Whether a run's objectives have fixed units in its training reward: not where it normalised each
    objective's advantage column over the batch (``algo.objective_advantage_norm``)."""
    return not bool(algo.get("objective_advantage_norm", False))


def require_fixed_units(algo: dict) -> None:
    """A ``ValueError`` for a run whose objectives have no fixed units (:func:`fixed_units`)."""
    if not fixed_units(algo):
        raise ValueError(
            "this policy was trained with algo.objective_advantage_norm (each objective's advantages "
            "normalised over the batch): its sub-rewards have no fixed units; use comparisons.units=raw "
            "(or auto, the default, which reads them raw)"
        )


def training_reward(data, scales: torch.Tensor, reward_scale: float, gamma: float | None = None) -> torch.Tensor:
    """``reward_scale * (task_reward + Σ_k w_k s_k r_k)`` for every step of ``data`` [envs, T]: the
    paper's scalarisation w·r with each objective's sub-reward scaled by s_k (ones by default), where
    w is the prompt the action was taken under (``reward_weights`` at the step, not at ``next``).
    Where the env emits ``potential``, r_k includes its shaping term (:func:`potential_shaping`)."""
    task, sub = _reward_parts(data, gamma)
    w = data["reward_weights"].float()
    return reward_scale * (task + (w * scales * sub).sum(-1, keepdim=True))


def _reward_parts(data, gamma: float | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The step's task reward [..., 1] (zeros for an env without one) and sub-rewards [..., K], the
    latter shaped by the env's potentials where it emits them (and ``gamma`` is given)."""
    nxt = data["next"]
    sub = nxt["sub_rewards"].float()
    task = nxt["task_reward"].float() if "task_reward" in nxt.keys() else torch.zeros_like(sub[..., :1])
    if gamma is not None and "potential" in data.keys():
        sub = sub + potential_shaping(data, gamma)
    return task, sub


def end_returns_at_time_limit(data) -> None:
    """Mark the steps where an episode was cut at ``env.max_steps`` as terminations (in place), so GAE
    does not bootstrap past them (``algo.time_limit_terminal``). The state observation holds the
    elapsed fraction of the episode, so a time-out is part of the task's MDP: touring until the limit
    ends with nothing, as in the eval, where it is a failure (a rollout storage that masks the return
    at every episode end does the same). Left bootstrapped (the default), a policy is never taught
    that the step limit exists: its value at the limit still holds the success it will not reach."""
    data.set(("next", "terminated"), data["next", "terminated"] | data["next", "truncated"])


def potential_shaping(data, gamma: float) -> torch.Tensor:
    """``γ Φ(s_{t+1}) − Φ(s_t)`` [envs, T, K] per objective, with Φ = 0 after a termination (Ng et al.
    1999: adding it changes no optimal policy; a truncated episode keeps γ Φ(s_T), which the bootstrapped
    value then balances). It turns a delayed reward into an immediate one: e.g. ``Done`` next to unseen
    objects costs their potential at once instead of the rewards a few steps later that it forgoes."""
    phi, phi_next = data["potential"].float(), data["next", "potential"].float()
    alive = (~data["next", "terminated"]).float()
    return gamma * phi_next * alive - phi


def objective_rewards(data, scales: torch.Tensor, reward_scale: float, gamma: float | None = None) -> torch.Tensor:
    """``reward_scale * [task_reward, s_1 r_1, ..., s_K r_K]`` [envs, T, 1 + K]: the columns of the
    training reward before the prompt weighs them, for the per-objective critic. The training reward
    of :func:`training_reward` is their dot product with ``[1, w]``."""
    task, sub = _reward_parts(data, gamma)
    return reward_scale * torch.cat([task, scales * sub], -1)


class ObjectiveGAE(GAE):
    """TorchRL's GAE over 1 + K reward and value columns at once: the one done flag per step is
    broadcast to every column (``_prepare_signals`` is GAE's hook for this)."""

    def _prepare_signals(self, reward, done, terminated, value):
        return reward, done.expand_as(value), terminated.expand_as(value)


def combine_advantages(
    advantages: torch.Tensor,
    w: torch.Tensor,
    normalize: bool = False,
    rewards: torch.Tensor | None = None,
    objective_factor: float = 1.0,
) -> torch.Tensor:
    """The policy's advantage ``A_task + Σ_k w_k A_k`` [..., 1] from the per-objective GAE advantages
    [..., 1 + K] and the prompt ``w`` [..., K] the action was taken under.

    GAE is linear in rewards and values, so with a per-objective critic this equals GAE on the
    scalarised reward with ``V = V_task + Σ_k w_k V_k``: the same policy gradient, with a critic that
    does not have to learn how the return depends on w. ``normalize`` divides each column by its std
    over the batch first (``algo.objective_advantage_norm``), so that a prompt trades the task against
    each objective in units of that objective's spread of advantages rather than of its reward scale:
    a deviation from the paper's w·r that replaces hand-set ``objective_scales``. With ``rewards`` (the
    [..., 1 + K] reward columns), a column whose reward is zero over the whole batch is dropped
    instead of normalised (its advantages are the critic's error alone); a constant nonzero reward
    (time efficiency) is kept, since its return is set by when the episode ends. ``objective_factor`` (a number
    or K per-objective numbers) multiplies the objectives' columns: after normalising, the scales'
    schedule (the task first) and ``algo.objective_advantage_gains`` act here."""
    if normalize:
        flat = advantages.reshape(-1, advantages.shape[-1])
        sd = flat.std(0)
        if rewards is not None:  # a column with no reward at all (FleeNav's task) has only critic noise
            # (a constant nonzero reward, time efficiency's -0.01 a step, is kept: its return is the length)
            live = rewards.reshape(-1, rewards.shape[-1]).abs().amax(0) > 0
            sd = torch.where(live, sd, torch.full_like(sd, float("inf")))
        advantages = advantages / sd.clamp(min=1e-8)
    coef = torch.cat([torch.ones_like(w[..., :1]), objective_factor * w.to(advantages.dtype)], -1)
    return (advantages * coef).sum(-1, keepdim=True)


def relabel_prompts(data, fraction: float) -> None:
    """Give a share of the batch's env sequences a fresh prompt ``w' ~ Dirichlet(1)`` for the update.

    The env's dynamics do not depend on w and every step logs all K sub-rewards, so a sequence
    collected under w is also a sample for w': its training reward is recomputed under w', the critic
    and GAE see w', and the loss's ratio ``π_θ(a | s, w') / π_old(a | s, w)`` keeps the behaviour
    log-probability, an importance weight that PPO's clip bounds. While the policy barely reads w the
    ratio is near 1 and the same steps give contrasting advantages under two prompts, which is the
    signal a prompt-following policy needs; as the policy comes to depend on w, the clip drops the
    relabelled steps whose actions w' would not take. Draws use torch's global generator (seeded).
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"algo.relabel_fraction must lie in [0, 1], got {fraction}")
    n_envs, k = data.shape[0], data["reward_weights"].shape[-1]
    n = int(round(fraction * n_envs))
    if n == 0 or k < 2:
        return
    idx = torch.randperm(n_envs, device=data.device)[:n]
    e = -torch.log(torch.rand(n, k, device=data.device).clamp(min=1e-12))  # Dirichlet(1) = normalised Exp(1)
    w = (e / e.sum(-1, keepdim=True))[:, None, :].expand(n, data.shape[1], k)
    for key in ("reward_weights", ("next", "reward_weights")):
        if key in data.keys(True):
            values = data.get(key).clone()
            values[idx] = w.to(values.dtype)
            data.set(key, values)


def _write_summary(run_dir: Path, summary: dict, ctx: DistributedContext) -> None:
    if ctx.is_main:
        (run_dir / "summary.json").write_text(json.dumps(summary, indent=1))


def rollout_length(frames: int, base: int, schedule: list) -> int:
    """Steps per env per update at ``frames`` (paper preset: 32 → 64 after 10M → 128 after 20M)."""
    length = base
    for threshold, value in sorted(schedule):
        if frames >= float(threshold):
            length = int(value)
    return length


def schedule_factor(frames: int, schedule: list) -> float:
    """Piecewise-linear factor at ``frames`` from ``[[frames, factor], ...]`` (sorted by frames; held
    constant before the first point and after the last); 1 for an empty schedule."""
    points = sorted((float(f), float(v)) for f, v in schedule)
    if not points:
        return 1.0
    if frames <= points[0][0]:
        return points[0][1]
    for (f0, v0), (f1, v1) in zip(points, points[1:]):
        if frames <= f1:
            return v0 + (v1 - v0) * (frames - f0) / max(f1 - f0, 1e-9)
    return points[-1][1]


def state_episodes(state: dict | None) -> int:
    return int(state["counters"].get("episodes", 0)) if state else 0


class EpisodeWindow:
    """Per-episode sums of the K sub-rewards, returns and end-of-episode metrics over the last episodes.

    Episodes span collector batches, so the running sums carry over; the loop is over time steps of
    a batch (vectorised over envs). Also logs, per objective, the correlation between ``w_k`` and the
    episode's sub-return ``k`` across episodes: positive when the policy responds to its prompt.
    """

    METRICS = ALL_EPISODE_METRICS

    def __init__(self, objectives: list[str], size: int, n_envs: int):
        self.objectives = objectives
        self.sub = torch.zeros(n_envs, len(objectives))
        self.ret = torch.zeros(n_envs)
        self.rows: deque = deque(maxlen=size)
        self.episodes_total = 0

    def add(self, data) -> None:
        nxt = data["next"]
        done = nxt["done"].reshape(data.shape).cpu()
        sub = nxt["sub_rewards"].reshape(*data.shape, -1).float().cpu()
        rew = nxt["reward"].reshape(data.shape).float().cpu()
        w = data["reward_weights"].reshape(*data.shape, -1).float().cpu()
        metrics = {m: nxt[m].reshape(data.shape).float().cpu() for m in self.METRICS if m in nxt.keys()}
        for t in range(data.shape[1]):
            self.sub += sub[:, t]
            self.ret += rew[:, t]
            ended = done[:, t].nonzero().flatten()
            for i in ended.tolist():
                self.rows.append(
                    {
                        "w": w[i, t],
                        "sub": self.sub[i].clone(),
                        "return": float(self.ret[i]),
                        **{m: float(v[i, t]) for m, v in metrics.items()},
                    }
                )
            self.sub[ended] = 0
            self.ret[ended] = 0
            self.episodes_total += len(ended)

    def reached(self, stop: dict, summary: dict) -> bool:
        """Whether the window is full and ``summary`` (this update's :meth:`summary`) has a mean of
        ``stop["metric"]`` of at least ``stop["at_least"]``."""
        value = summary.get(stop["metric"])
        return len(self.rows) == self.rows.maxlen and value is not None and value >= float(stop["at_least"])

    def summary(self) -> dict:
        if not self.rows:
            return {}
        rows = list(self.rows)
        out = {"train/episodes": self.episodes_total, "train/return": sum(r["return"] for r in rows) / len(rows)}
        for m in self.METRICS:
            if m in rows[0]:
                out[f"train/{m}"] = sum(r[m] for r in rows) / len(rows)
        sub = torch.stack([r["sub"] for r in rows])
        w = torch.stack([r["w"] for r in rows])
        for k, name in enumerate(self.objectives):
            out[f"sub_return/{name}"] = float(sub[:, k].mean())
            if len(rows) >= 8:
                corr = _pearson(w[:, k], sub[:, k])
                if not math.isnan(corr):
                    out[f"respond/{name}"] = corr
        return out


def _pearson(x: torch.Tensor, y: torch.Tensor) -> float:
    x, y = x - x.mean(), y - y.mean()
    denom = float(x.norm() * y.norm())
    return float((x * y).sum()) / denom if denom > 1e-12 else float("nan")


def _raise_on_sigterm():
    """SIGTERM (a scheduler stopping the job) ends training like Ctrl-C: checkpoint, then exit."""

    def handler(signum, frame):
        raise KeyboardInterrupt("SIGTERM")

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        warnings.warn("not in the main thread: SIGTERM will not checkpoint", stacklevel=2)
        return signal.getsignal(signal.SIGTERM)


__all__ = ["CheckpointError", "EpisodeWindow", "rollout_length", "train"]


def _restore_sigterm(previous) -> None:
    try:
        signal.signal(signal.SIGTERM, previous)
    except ValueError:
        pass
