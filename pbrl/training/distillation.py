"""Per-prompt distillation from specialist teachers (beyond the paper; off by default).

``algo.teachers: {objective: checkpoint}`` names, per objective, a trained policy (typically the
Prioritized EmbCLIP specialist of that objective, ``pbrl train baseline=prioritized
baseline.objective=k``). Every training sample whose prompt prioritises objective k — its largest
weight is w_k and w_k ≥ ``algo.teacher_min_weight`` — adds

    coef · KL(π_teacher_k(· | o_≤t) ‖ π_θ(· | o_≤t, w))

to the PPO loss, averaged over all samples of the minibatch (so ``coef`` weighs a teacher's sample
as the PPO objective weighs any sample), with ``coef`` piecewise linear in frames
(``algo.teacher_coef_schedule``). Why: a fixed-prompt specialist learns behaviours (the object
detour) that the promptable policy, trained on one scalarised advantage over all prompts, does not
find at the same incentive (docs/training.md, sessions 18–20); the KL shows it the behaviour under
the prompts it belongs to, and PPO keeps what pays.

With ``algo.teacher_blend: true`` every sample is taught instead, by the mixture of its prompt's
teachers, each at its weight: the target is Σ_k ŵ_k π_teacher_k with ŵ_k ∝ w_k^p over the taught
objectives (p = ``algo.teacher_blend_power``), and the sample's KL counts with the taught share
Σ_taught w_k^p / Σ_all w_k^p. Why: the prioritised mask teaches the specialist's behaviour as a step
at w_k = 0.5, and the student copies it at every prompt near it, so a sweep over w_k sees a flat
response above w_k ≈ 0.4 (docs/training.md, session 23); the mixture grows the specialist's share
with w_k, so the taught response grows with it.

Above the threshold m the prioritised target can be graded in e = (w_k − m)/(1 − m), since one
specialist trained at w_k = m otherwise teaches every stronger prompt the same behaviour:
``algo.teacher_guide`` λ moves it to softmax(log π_k + λ·e·(log π_k − log π_base)), more of what sets
the specialist apart from ``algo.teacher_base`` (the run it was fine-tuned from, replayed at the
specialist's own w: what fine-tuning changed; ``algo.teacher_base_prompt=sample``, session 29's,
replays it at the sample's w, which also subtracts the base's own response to w_k);
``teacher_sharpen`` g to softmax((1 + g·e) log π_k); ``teacher_fade`` f (one for all or one per
objective, as λ) weighs the KL by 1 − f·e, so f < 0 copies the specialist more closely the stronger
the prompt (docs/training.md, sessions 29, 30, 32 and 33).

The teachers are recurrent: :meth:`PromptTeachers.annotate` runs each teacher over an update's
``[envs, time]`` batch once (no grad), carrying its own GRU state across batches per env and
zeroing it where ``is_init`` is set, exactly as its own rollout would have.
"""

from __future__ import annotations

from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.modules import set_recurrent_mode

from pbrl.training.checkpoint import CheckpointError, load_policy
from pbrl.training.config import fade_values, guide_values

TEACHER_LOG_PROBS = "teacher_log_probs"
TEACHER_MASK = "teacher_mask"
TEACHER_WEIGHT = "teacher_weight"
WEIGHTS_KEY = "reward_weights"


def _own_prompt(bundle, model, device) -> torch.Tensor | None:
    """The fixed w a weight-reading teacher was trained at (``env.reward_weights.mode: fixed``), else None.

    A promptable network fine-tuned at one prompt (``init_from`` + a fixed w) is a specialist of that
    prompt: it is run at that w, not at the student's sample's w, which it was not trained on."""
    rw = bundle.config["env"].get("reward_weights") or {}
    if rw.get("mode") != "fixed" or WEIGHTS_KEY not in model.trunk.in_keys:
        return None
    return torch.as_tensor(rw["weights"], dtype=torch.float32, device=device)


def per_objective(values: dict, objectives: list[str], name: str) -> list[float]:
    """A checked ``algo.teacher_guide`` or ``teacher_fade`` per objective: ``{None: x}`` x for all, else
    ``{objective: x}`` (others 0)."""
    if None in values:
        return [float(values[None])] * len(objectives)
    unknown = sorted(set(values) - set(objectives))
    if unknown:
        raise ValueError(f"{name}: {unknown} are not objectives ({objectives})")
    return [float(values.get(o, 0.0)) for o in objectives]


def teacher_kl(student_logits: torch.Tensor, teacher_log_probs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Per-sample KL(teacher ‖ student) over the last (action) dim, zero where ``mask`` is false."""
    log_s = torch.log_softmax(student_logits, dim=-1)
    kl = (teacher_log_probs.exp() * (teacher_log_probs - log_s)).sum(-1)
    return torch.where(mask, kl, torch.zeros_like(kl))


def blend_teachers(
    weights: torch.Tensor, taught: list[int], log_probs: list[torch.Tensor], power: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The prompt-weighted mixture of the teachers and the share of the prompt it covers.

    ``weights`` [..., K]; ``taught[i]`` the objective of ``log_probs[i]`` [..., A]. Returns
    (log Σ_i ŵ_i π_i [..., A], Σ_taught w_k^p / Σ_all w_k^p [...]), ŵ_i = w_{k_i}^p / Σ_taught w_k^p."""
    wp = weights.clamp(min=0).pow(power)
    mine = wp[..., taught]  # [..., n_teachers]
    mass = mine.sum(-1)
    mine = torch.where(mass[..., None] > 0, mine, torch.ones_like(mine))  # untaught (share 0): a finite target
    log_w = torch.log(mine / mine.sum(-1, keepdim=True))
    mixed = torch.logsumexp(log_w[..., None] + torch.stack(log_probs, dim=-2), dim=-2)
    return mixed, mass / wp.sum(-1).clamp(min=1e-12)


class PromptTeachers:
    """The teachers of ``algo.teachers``, their GRU states per env, and the loss term they add."""

    def __init__(self, algo: dict, objectives: list[str], task: str, probe_env, n_envs: int, device):
        spec = algo.get("teachers") or {}  # its type and teacher_min_weight: pbrl.training.config.check_train_config
        self.min_weight = float(algo.get("teacher_min_weight", 0.5))
        self.blend = bool(algo.get("teacher_blend", False))
        self.blend_power = float(algo.get("teacher_blend_power", 1.0))
        self.sharpen = float(algo.get("teacher_sharpen", 0.0))
        self.fade = per_objective(fade_values(algo.get("teacher_fade", 0.0)), objectives, "algo.teacher_fade")  # [K]
        self.guide = per_objective(guide_values(algo.get("teacher_guide", 0.0)), objectives, "algo.teacher_guide")
        self.base_prompt = str(algo.get("teacher_base_prompt", "teacher"))
        self.teachers = []  # (objective index, actor-critic, recurrent-state key, GRU state [envs, L, H])
        self.own_prompts = []  # per teacher: the w it is shown (its own fixed w, or a guided teacher's), else None
        self.same_as = []  # per teacher: the index of an earlier teacher of the same checkpoint and w (run once), else None
        self.base_of = {}  # guided objective k -> the index of the base replayed for its guide
        if not spec:  # no reset of the probe env either: the default path draws no extra random numbers
            return
        first = probe_env.reset()  # a real observation (a fake one has w = 0, off the simplex)
        first.set("is_init", torch.ones(*first.shape, 1, dtype=torch.bool))
        self._loaded = {}  # (resolved path, w shown or None) -> teacher index
        self._models = {}  # resolved path -> (model, its own fixed w or None): one load per checkpoint
        self._context = (task, list(objectives), first, n_envs, device)
        for name, path in spec.items():
            if name not in objectives:
                raise ValueError(f"algo.teachers: {name!r} is not an objective of task {task!r} ({objectives})")
            self._add(objectives.index(name), f"algo.teachers.{name}", path)
        if any(self.guide):  # the reference the guided targets extrapolate away from
            for i, (k, *_) in enumerate(list(self.teachers)):
                if self.guide[k] and k not in self.base_of:  # at teacher k's own w, or (sample) at each sample's
                    shown = self.own_prompts[i] if self.base_prompt == "teacher" else None
                    self.base_of[k] = self._add(-1, "algo.teacher_base", algo.get("teacher_base"), shown)

    def _add(self, k: int, label: str, path, shown=False) -> int:
        """Load (once per checkpoint) and append a teacher of objective k (-1: the guide's base); its index.

        ``shown``: the w it is run at, None for each sample's own; False (teachers): its own fixed w."""
        task, objectives, first, n_envs, device = self._context
        if not Path(str(path)).exists():
            raise FileNotFoundError(f"{label}: no checkpoint at {path}")
        resolved = Path(str(path)).resolve()
        if resolved not in self._models:
            bundle = load_policy(path, map_location=device)
            if bundle.task != task or bundle.objectives != list(objectives):
                raise CheckpointError(
                    f"{label}: {path} was trained on {bundle.task} {bundle.objectives}, not {task} {list(objectives)}"
                )
            model = bundle.actor_critic.to(device)
            try:  # reads this env's observation (a teacher of another obs_mode or state layout cannot)
                with torch.no_grad():
                    model.get_policy_operator()(first.to(device))
            except Exception as e:  # noqa: BLE001 - the message names the mismatch
                raise CheckpointError(
                    f"{label}: {path} cannot read this env's observations ({type(e).__name__}: "
                    f"{str(e).splitlines()[0] if str(e) else ''})"
                ) from None
            self._models[resolved] = (model, _own_prompt(bundle, model, device))
        model, own = self._models[resolved]
        prompt = own if shown is False else shown
        key = (resolved, None if prompt is None else tuple(prompt.tolist()))
        if key in self._loaded:  # e.g. the first run teaching two prompts: one forward pass
            j = self._loaded[key]
            self.teachers.append((k, *self.teachers[j][1:]))
            self.own_prompts.append(self.own_prompts[j])
            self.same_as.append(j)
            return len(self.teachers) - 1
        self._loaded[key] = len(self.teachers)
        core = model.recurrent_core
        state = torch.zeros(n_envs, core.gru.num_layers, core.gru.hidden_size, device=device)
        self.teachers.append((k, model, core.in_keys[1], state))
        self.own_prompts.append(prompt)
        self.same_as.append(None)
        return len(self.teachers) - 1

    def __bool__(self) -> bool:
        return bool(self.teachers)

    def mask(self, weights: torch.Tensor, k: int) -> torch.Tensor:
        """Samples whose prompt prioritises objective k: w_k is the largest weight and ≥ min_weight."""
        return (weights.argmax(-1) == k) & (weights[..., k] >= self.min_weight)

    def excess(self, weights: torch.Tensor, k: int) -> torch.Tensor:
        """(w_k − m) / (1 − m), clamped at 0: how far a prompt goes beyond the teachers' threshold m."""
        return ((weights[..., k] - self.min_weight) / max(1.0 - self.min_weight, 1e-6)).clamp(min=0.0)

    @torch.no_grad()
    def annotate(self, data: TensorDictBase) -> None:
        """Write each sample's teacher log-probabilities, mask and KL weight into the ``[envs, time]`` batch."""
        weights = data[WEIGHTS_KEY]
        is_init = data["is_init"].squeeze(-1)
        per_teacher = []
        for i, (k, model, key, state) in enumerate(self.teachers):
            if self.same_as[i] is not None:
                per_teacher.append(per_teacher[self.same_as[i]])
                continue
            keys = [key_ for key_ in model.trunk.in_keys if key_ != key and key_ in data.keys(True)]
            td = data.select(*keys, "is_init").clone(False)
            if self.own_prompts[i] is not None:  # a promptable net fine-tuned at one w is shown that w
                td.set(WEIGHTS_KEY, self.own_prompts[i].expand_as(weights))
            hidden = torch.zeros(*data.shape, *state.shape[1:], device=state.device)
            hidden[:, 0] = torch.where(is_init[:, 0, None, None], torch.zeros_like(state), state)
            td.set(key, hidden)
            with set_recurrent_mode(True):
                model.trunk(td)
            logits = model.get_policy_head().get_dist(td).logits
            # the teacher's state after the batch's last step is its state at the next batch's first
            self.teachers[i] = (k, model, key, td.get(("next", key))[:, -1].clone())
            per_teacher.append(torch.log_softmax(logits, dim=-1))
        if self.blend:
            log_probs, share = blend_teachers(weights, [t[0] for t in self.teachers], per_teacher, self.blend_power)
            any_mask = share > 0
        else:
            log_probs = torch.zeros_like(per_teacher[0])
            any_mask = torch.zeros(weights.shape[:-1], dtype=torch.bool, device=weights.device)
            share = torch.zeros(weights.shape[:-1], device=weights.device)
            for (k, *_), lp in zip(self.teachers, per_teacher):
                if k < 0:  # the guide's reference teaches nothing itself
                    continue
                m, beyond = self.mask(weights, k), self.excess(weights, k)
                if self.sharpen:  # a stronger prompt than the teacher's: a more decided copy of it
                    lp = torch.log_softmax(lp * (1.0 + self.sharpen * beyond)[..., None], dim=-1)
                if self.guide[k]:  # ... or more of what sets the teacher apart from the reference
                    base = per_teacher[self.base_of[k]]
                    lp = torch.log_softmax(lp + (self.guide[k] * beyond)[..., None] * (lp - base), dim=-1)
                log_probs = torch.where(m[..., None], lp, log_probs)
                share = torch.where(
                    m, 1.0 - self.fade[k] * beyond, share
                )  # f > 0: PPO alone takes over; f < 0: the copy
                any_mask |= m
        data.set(TEACHER_LOG_PROBS, log_probs)
        data.set(TEACHER_MASK, any_mask)
        data.set(TEACHER_WEIGHT, share)

    def loss(self, mb: TensorDictBase, student_logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean over the minibatch's samples of the weighted KL, mean KL over the taught samples)."""
        mask = mb[TEACHER_MASK]
        kl = teacher_kl(student_logits, mb[TEACHER_LOG_PROBS], mask)
        return (kl * mb[TEACHER_WEIGHT]).mean(), kl.sum().detach() / mask.sum().clamp(min=1)
