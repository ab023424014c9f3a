"""The training config as the loop reads it: resolved to plain dicts, checked, baselines applied."""

from __future__ import annotations

import math

from pbrl.configs import to_plain
from pbrl.configs.schema import PPOConfig, check_known_keys, field_names

__all__ = [
    "ALGO_KEYS",
    "BASELINES",
    "to_plain",
    "check_train_config",
    "check_stop_when",
    "episode_metric_names",
    "check_clip_weights",
    "spiked_weights",
    "apply_baseline",
]

ALGO_KEYS = field_names(PPOConfig)  # Hydra checks composed configs; this checks plain dicts from Python
BASELINES = ("promptable", "embclip", "prioritized")


def _per_objective_values(value, name: str, ok, rule: str) -> dict:
    """``{objective: number}`` as given, or ``{None: number}`` for one number for all; each must pass ``ok``."""
    values = dict(value) if isinstance(value, dict) else {None: value}
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and ok(v) for v in values.values()):
        raise ValueError(f"{name} must be a {rule} or {{objective: {rule}}}, got {value!r}")
    return values


def guide_values(guide) -> dict:
    """``algo.teacher_guide`` checked: ``{objective: λ}`` as given, or ``{None: λ}`` for one λ for all."""
    return _per_objective_values(guide, "algo.teacher_guide", lambda v: 0.0 <= v < math.inf, "number >= 0")


def fade_values(fade) -> dict:
    """``algo.teacher_fade`` checked, as :func:`guide_values`: any finite f <= 1 (above 1 a strong prompt's KL
    would count < 0; NaN fails the comparison)."""
    return _per_objective_values(fade, "algo.teacher_fade", lambda v: -math.inf < v <= 1.0, "finite number <= 1")


def check_train_config(c: dict) -> None:
    """Errors that name the bad entry, before anything is built or written."""
    a = c["algo"]
    check_known_keys(a, ALGO_KEYS, "algo")
    for k in ("lr", "clip_epsilon", "gamma", "lmbda", "max_grad_norm"):
        if not float(a[k]) > 0:
            raise ValueError(f"algo.{k} must be > 0, got {a[k]}")
    for k in ("epochs", "minibatches", "rollout_length"):
        if int(a[k]) < 1:
            raise ValueError(f"algo.{k} must be >= 1, got {a[k]}")
    if a["value_loss"] not in ("l2", "smooth_l1", "l1"):
        raise ValueError(f"algo.value_loss must be l2, smooth_l1 or l1, got {a['value_loss']!r}")
    if a["clip_value"] not in (True, False) and not float(a["clip_value"]) > 0:
        raise ValueError(
            f"algo.clip_value must be true (clip at clip_epsilon), false, or a positive number, got {a['clip_value']}"
        )
    if not float(a["reward_scale"]) > 0:
        raise ValueError(f"algo.reward_scale must be > 0, got {a['reward_scale']}")
    if a["lr_schedule"] not in ("constant", "linear"):
        raise ValueError(f"algo.lr_schedule must be 'constant' or 'linear', got {a['lr_schedule']!r}")
    for _frames, length in a["rollout_schedule"]:
        if int(length) % int(a["rollout_length"]):
            raise ValueError(
                f"algo.rollout_schedule length {length} is not a multiple of rollout_length {a['rollout_length']}"
            )
    for key, what in (
        ("objective_scale_schedule", "factor"),
        ("entropy_coef_schedule", "coef"),
        ("teacher_coef_schedule", "coef"),
    ):
        for point in a[key]:
            if len(point) != 2 or not float(point[0]) >= 0 or not float(point[1]) >= 0:
                raise ValueError(f"algo.{key} must be [[frames, {what}], ...] with frames, {what} >= 0; got {point}")
    threads = c.get("update_threads")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"update_threads must be a positive integer or null (= torch_threads), got {threads!r}")
    ranks = c.get("ranks", 1)
    if isinstance(ranks, bool) or not isinstance(ranks, int) or ranks < 1:
        raise ValueError(f"ranks must be a positive integer (learner processes on this machine), got {ranks!r}")
    col = c["collector"]
    if int(col["num_workers"]) < 1 or int(col["total_frames"]) < 1:
        raise ValueError(f"collector.num_workers and collector.total_frames must be >= 1, got {col}")
    n_envs = int(col["num_workers"]) * int(c["env"].get("num_envs", 1))
    if n_envs % int(a["minibatches"]):
        raise ValueError(
            f"algo.minibatches={a['minibatches']} must divide the number of envs ({n_envs}): "
            "minibatches split whole sequences along the env dimension"
        )
    if c["baseline"]["name"] not in BASELINES:
        raise ValueError(f"unknown baseline {c['baseline']['name']!r}; known: {BASELINES}")
    if not isinstance(a["teachers"], dict):
        raise ValueError(
            f"algo.teachers must map objectives to checkpoints, e.g. {{object_exploration: run/last.pt}}; got {a['teachers']!r}"
        )
    if not 0.0 < float(a["teacher_min_weight"]) <= 1.0:
        raise ValueError(f"algo.teacher_min_weight must lie in (0, 1], got {a['teacher_min_weight']}")
    if not 0.0 < float(a["teacher_blend_power"]) < float("inf"):
        raise ValueError(f"algo.teacher_blend_power must be a finite number > 0, got {a['teacher_blend_power']}")
    if not 0.0 <= float(a["teacher_sharpen"]) < float("inf"):
        raise ValueError(f"algo.teacher_sharpen must be a finite number >= 0, got {a['teacher_sharpen']}")
    faded = any(fade_values(a["teacher_fade"]).values())  # its names: PromptTeachers, before any work
    guided = any(guide_values(a["teacher_guide"]).values())  # its names: PromptTeachers, before any work
    if guided and not a["teachers"]:
        raise ValueError("algo.teacher_guide moves the targets of algo.teachers, and there are none")
    if guided and not a["teacher_base"]:
        raise ValueError("algo.teacher_guide needs algo.teacher_base: the checkpoint the guided targets move away from")
    if a["teacher_base_prompt"] not in ("teacher", "sample"):
        raise ValueError(f"algo.teacher_base_prompt must be teacher or sample, got {a['teacher_base_prompt']!r}")
    if bool(a["teacher_blend"]) and (float(a["teacher_sharpen"]) or faded or guided):
        raise ValueError(
            "algo.teacher_sharpen, algo.teacher_fade and algo.teacher_guide grade the prioritised teachers: "
            "set algo.teacher_blend=false"
        )
    if not 0.0 <= float(a["relabel_fraction"]) <= 1.0:
        raise ValueError(f"algo.relabel_fraction must lie in [0, 1], got {a['relabel_fraction']}")
    if float(a["relabel_fraction"]) > 0 and c["baseline"]["name"] != "promptable":
        raise ValueError(
            f"algo.relabel_fraction needs a prompt-conditioned policy; baseline={c['baseline']['name']} "
            "trains on one fixed w: set algo.relabel_fraction=0"
        )
    if bool(a["objective_advantage_norm"]) and c["model"].get("critic", "scalar") != "per_objective":
        raise ValueError(
            "algo.objective_advantage_norm needs model.critic=per_objective (one advantage column per objective)"
        )
    if a["objective_advantage_gains"] is not None and not bool(a["objective_advantage_norm"]):
        raise ValueError(
            "algo.objective_advantage_gains weigh the normalised advantage columns: set algo.objective_advantage_norm=true"
        )
    if c["device"] not in ("auto", "cpu", "cuda") and not str(c["device"]).startswith("cuda:"):
        raise ValueError(f"device must be auto, cpu or cuda[:i], got {c['device']!r}")
    if c["env"].get("task") in ("objectnav", "fleenav"):
        from pbrl.envs.tasks.objectives import FLEENAV_OBJECTIVES, OBJECTNAV_OBJECTIVES, ObjectiveConfig
        from pbrl.training.ppo import objective_scales

        ObjectiveConfig.from_dict(c["env"].get("objectives"))
        names = OBJECTNAV_OBJECTIVES if c["env"]["task"] == "objectnav" else FLEENAV_OBJECTIVES
        for key in ("objective_scales", "objective_advantage_gains"):
            objective_scales(a[key], names, "cpu", key=key)
        logged = episode_metric_names(c["env"]["task"], list(names))
    else:  # mo_gym: the objectives come from the env; train() checks the metric once it has them
        logged = None
    check_stop_when(col.get("stop_when"), logged)
    check_clip_weights(c)


def episode_metric_names(task: str | None, objectives: list[str]) -> list[str]:
    """The names the training loop logs per episode window for a task (``respond/*`` once 8 episodes ended)."""
    from pbrl.envs.tasks import EPISODE_METRICS

    return (
        ["train/episodes", "train/return"]
        + [f"train/{m}" for m in EPISODE_METRICS.get(task, ())]
        + [f"{kind}/{name}" for kind in ("sub_return", "respond") for name in objectives]
    )


def check_stop_when(stop, metrics: list[str] | None = None) -> None:
    """``collector.stop_when``: null, or ``{metric: <a logged episode metric>, at_least: <finite number>}``;
    with ``metrics`` (the names the run logs) the metric must be one of them."""
    if stop is None:
        return
    example = "e.g. collector.stop_when={metric:sub_return/house_exploration,at_least:2.5}"
    if not isinstance(stop, dict) or set(stop) != {"metric", "at_least"}:
        raise ValueError(f"collector.stop_when must be null or {{metric, at_least}} ({example}), got {stop!r}")
    try:
        ok = math.isfinite(float(stop["at_least"])) and not isinstance(stop["at_least"], bool)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"collector.stop_when.at_least must be a finite number, got {stop['at_least']!r}")
    if metrics is not None and stop["metric"] not in metrics:
        raise ValueError(
            f"collector.stop_when.metric: {stop['metric']!r} is not a logged episode metric; known: {metrics}"
        )


def check_clip_weights(c: dict) -> None:
    """CLIP RN50 trains only on weights that were asked for: a file / ``open_clip:<tag>``, or
    ``weights=random`` said explicitly (then normalised to None, the encoder's random init, with a
    warning). A missing value (``???`` in model/clip_rn50.yaml, or null) is an error naming the key."""
    import warnings

    ve = (c.get("model") or {}).get("visual_encoder") or {}
    if ve.get("name") != "clip_rn50":
        return
    w = ve.get("weights")
    if w is None or str(w).strip() in ("", "???"):
        raise ValueError(
            "model.visual_encoder.weights is required for clip_rn50: give a local RN50 file "
            "(model.visual_encoder.weights=/path/to/RN50.pt, OpenAI's or open_clip's), open_clip:<tag>, "
            "or model.visual_encoder.weights=random to train on a randomly initialised CLIP trunk "
            "(not the paper's setting)"
        )
    if str(w) == "random":
        warnings.warn(
            "model.visual_encoder.weights=random: the CLIP RN50 trunk is randomly initialised "
            "(and frozen unless model.visual_encoder.frozen=false), not the paper's pretrained CLIP",
            stacklevel=2,
        )
        ve["weights"] = None


def spiked_weights(k: int, objective: int, nu: float) -> list[float]:
    """The prioritised weight vector: objective ``objective`` ``nu`` times each other one, summing to 1."""
    if not 0 <= objective < k:
        raise ValueError(f"objective index {objective} out of range for K={k}")
    if not nu > 0:
        raise ValueError(f"nu must be > 0, got {nu}")
    raw = [float(nu) if i == objective else 1.0 for i in range(k)]
    return [x / sum(raw) for x in raw]


def apply_baseline(c: dict, num_objectives: int) -> dict:
    """EmbCLIP: fixed uniform w, no weight input. Prioritized EmbCLIP: fixed spiked w, no weight input."""
    name = c["baseline"]["name"]
    if name == "promptable":
        return c
    k = num_objectives
    if name == "embclip":
        w = [1.0 / k] * k
    else:
        w = spiked_weights(k, int(c["baseline"]["objective"]), float(c.get("nu", 4)))
    c["env"]["reward_weights"] = {"mode": "fixed", "weights": w}
    c["model"]["weight_encoder"] = {"name": "none"}
    return c
