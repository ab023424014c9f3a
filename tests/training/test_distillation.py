"""Per-prompt distillation (``algo.teachers``): the KL by hand, the teacher's recurrent replay, a run."""

import json
from pathlib import Path

import pytest
import torch

from pbrl.training.checkpoint import load_policy
from pbrl.training.distillation import (
    TEACHER_LOG_PROBS,
    TEACHER_MASK,
    TEACHER_WEIGHT,
    PromptTeachers,
    blend_teachers,
    teacher_kl,
)
from tests.training.smoke import GRID
from tests.training.smoke import train_smoke as _train


@pytest.fixture(scope="module")
def teacher(tmp_path_factory) -> Path:
    """A Prioritized EmbCLIP object-exploration specialist, trained for a few updates."""
    run = tmp_path_factory.mktemp("teacher") / "run"
    _train(run, *GRID, "baseline=prioritized", "baseline.objective=3", "collector.total_frames=128")
    return run / "checkpoints" / "last.pt"


def test_teacher_kl_is_the_kl_of_the_teacher_to_the_policy_where_masked():
    student = torch.tensor([[0.0, 1.0, 2.0], [1.0, 1.0, 1.0]])
    p = torch.tensor([[0.5, 0.25, 0.25], [0.2, 0.3, 0.5]])
    kl = teacher_kl(student, p.log(), torch.tensor([True, False]))
    q = torch.softmax(student[0], -1)
    by_hand = sum(p[0, a] * (p[0, a].log() - q[a].log()) for a in range(3))
    assert kl[0].item() == pytest.approx(by_hand.item(), rel=1e-6) and kl[1].item() == 0.0
    assert teacher_kl(p.log(), p.log(), torch.tensor([True, True])).abs().max() < 1e-6  # a copy costs nothing


def test_blend_is_the_prompt_weighted_mixture_of_the_teachers_by_hand():
    """Two teachers (objectives 0 and 2 of K = 3): at w = [0.6, 0.1, 0.3] and power 1 the target is
    (0.6 π_0 + 0.3 π_2) / 0.9 and the KL counts with the taught share 0.9; at power 2 the weights are
    0.36 and 0.09 of 0.46."""
    p0 = torch.tensor([0.7, 0.2, 0.1])
    p2 = torch.tensor([0.1, 0.3, 0.6])
    w = torch.tensor([[0.6, 0.1, 0.3], [0.0, 1.0, 0.0]])
    lp = [p0.log().expand(2, 3), p2.log().expand(2, 3)]
    mixed, share = blend_teachers(w, [0, 2], lp, 1.0)
    torch.testing.assert_close(mixed[0].exp(), (0.6 * p0 + 0.3 * p2) / 0.9)
    assert share.tolist() == pytest.approx([0.9, 0.0])  # a prompt on the untaught objective only: not taught
    assert torch.isfinite(mixed[1]).all()
    mixed, share = blend_teachers(w, [0, 2], lp, 2.0)
    torch.testing.assert_close(mixed[0].exp(), (0.36 * p0 + 0.09 * p2) / 0.45)
    assert share[0].item() == pytest.approx(0.45 / 0.46)


def test_no_teachers_touch_nothing():
    """Without ``algo.teachers`` the probe env is not reset (a reset would draw random numbers and
    change the default run's checkpoint) and the loss term is off."""

    class NoReset:
        def reset(self):
            raise AssertionError("the probe env was reset without teachers")

    teachers = PromptTeachers({"teachers": {}}, ["time_efficiency"], "objectnav", NoReset(), 4, "cpu")
    assert not teachers


def test_annotate_replays_the_teacher_as_its_own_rollout_across_batches_and_resets(teacher):
    """Two consecutive [envs, T] batches, annotated in order, give the log-probabilities the teacher
    computed step by step in its own rollout: its GRU state carries over the batch boundary and is
    zeroed at each episode start (episodes of ≤ 12 steps in 2 × 16 steps)."""
    bundle = load_policy(teacher)
    objectives = bundle.objectives
    prompt = [0.125, 0.125, 0.125, 0.5, 0.125]
    env = bundle.make_env(backend="grid", num_envs=4, max_steps=12, reward_weights={"mode": "fixed", "weights": prompt})
    torch.manual_seed(0)
    ref = env.rollout(32, bundle.actor_critic.get_policy_operator(), break_when_any_done=False)
    assert ref["is_init"][:, 1:].any()  # resets inside the sequence
    teachers = PromptTeachers(
        {"teachers": {"object_exploration": str(teacher)}, "teacher_min_weight": 0.5},
        objectives,
        "objectnav",
        env,
        4,
        "cpu",
    )
    for half in (slice(0, 16), slice(16, 32)):
        batch = ref[:, half].clone()
        batch.set("recurrent_state", torch.randn_like(batch["recurrent_state"]))  # the student's: not read
        teachers.annotate(batch)
        assert batch[TEACHER_MASK].all()
        want = torch.log_softmax(ref[:, half]["logits"], -1)
        torch.testing.assert_close(batch[TEACHER_LOG_PROBS], want, atol=1e-5, rtol=1e-5)
    env.close()


def test_mask_selects_prompts_that_prioritise_the_teachers_objective(teacher, tmp_path):
    env = load_policy(teacher).make_env(backend="grid", num_envs=1)
    names = ["time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety"]
    t = PromptTeachers(
        {"teachers": {"object_exploration": str(teacher)}, "teacher_min_weight": 0.4}, names, "objectnav", env, 1, "cpu"
    )
    w = torch.tensor(
        [
            [0.1, 0.1, 0.1, 0.6, 0.1],  # prioritised
            [0.2, 0.1, 0.1, 0.4, 0.2],  # exactly at the threshold
            [0.1, 0.1, 0.35, 0.35, 0.1],  # a tie with house: argmax is house
            [0.3, 0.2, 0.1, 0.3, 0.1],  # below the threshold
        ]
    )
    assert t.mask(w, 3).tolist() == [True, True, False, False]
    env.close()


def test_blended_annotation_teaches_every_prompt_by_its_share(teacher):
    """With ``teacher_blend`` the target is the teacher itself wherever only it teaches, and the
    sample's weight is its objectives' share of the prompt (power 1). One checkpoint teaching two
    objectives is loaded and run once, and counts with both weights."""
    bundle = load_policy(teacher)
    env = bundle.make_env(backend="grid", num_envs=4, max_steps=12)
    torch.manual_seed(0)
    batch = env.rollout(8, bundle.actor_critic.get_policy_operator(), break_when_any_done=False)
    algo = {
        "teachers": {"object_exploration": str(teacher), "safety": str(teacher)},
        "teacher_blend": True,
        "teacher_blend_power": 1.0,
    }
    t = PromptTeachers(algo, bundle.objectives, "objectnav", env, 4, "cpu")
    assert t.same_as == [None, 0] and t.teachers[1][1] is t.teachers[0][1]
    t.annotate(batch)
    w = batch["reward_weights"]
    share = w[..., 3] + w[..., 4]
    torch.testing.assert_close(batch[TEACHER_WEIGHT], share)
    assert batch[TEACHER_MASK].all()  # Dirichlet draws are > 0 everywhere
    torch.testing.assert_close(batch[TEACHER_LOG_PROBS], torch.log_softmax(batch["logits"], -1), atol=1e-5, rtol=1e-5)
    kl, _ = t.loss(batch, torch.zeros_like(batch["logits"]))  # a uniform student: KL = log A - H(teacher)
    lp = batch[TEACHER_LOG_PROBS]
    per = (lp.exp() * (lp - torch.log(torch.tensor(1.0 / lp.shape[-1])))).sum(-1)
    assert kl.item() == pytest.approx((per * share).mean().item(), rel=1e-5)
    env.close()


def test_sharpen_and_fade_grade_the_taught_prompts_beyond_the_threshold(teacher):
    """``teacher_sharpen`` g: a prompt at w_k beyond the threshold m is taught softmax(tau log pi),
    tau = 1 + g (w_k - m)/(1 - m); ``teacher_fade`` f: its KL counts 1 - f (w_k - m)/(1 - m) (f < 0:
    more). At m itself both leave the teacher as it is, and an untaught prompt stays untaught."""
    bundle = load_policy(teacher)
    env = bundle.make_env(backend="grid", num_envs=4, max_steps=12)
    torch.manual_seed(0)
    batch = env.rollout(8, bundle.actor_critic.get_policy_operator(), break_when_any_done=False)
    w = torch.tensor(
        [
            [0.025, 0.025, 0.025, 0.9, 0.025],  # (0.9 - 0.5) / 0.5 = 0.8 beyond
            [0.125, 0.125, 0.125, 0.5, 0.125],  # at the threshold
            [0.075, 0.075, 0.075, 0.7, 0.075],  # 0.4 beyond
            [0.2, 0.2, 0.2, 0.2, 0.2],  # untaught
        ]
    )
    batch.set("reward_weights", w[:, None].expand(4, batch.shape[1], 5).clone())
    algo = {"teachers": {"object_exploration": str(teacher)}, "teacher_sharpen": 1.0, "teacher_fade": 0.5}
    t = PromptTeachers(algo, bundle.objectives, "objectnav", env, 4, "cpu")
    t.annotate(batch)
    tau = torch.tensor([1.8, 1.0, 1.4, 1.0])[:, None, None]
    expected = torch.log_softmax(tau * torch.log_softmax(batch["logits"], -1), -1)
    taught = batch[TEACHER_MASK]
    assert taught.tolist() == [[True] * 8, [True] * 8, [True] * 8, [False] * 8]
    torch.testing.assert_close(batch[TEACHER_LOG_PROBS][:3], expected[:3], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(batch[TEACHER_WEIGHT][:, 0], torch.tensor([0.6, 1.0, 0.8, 0.0]))
    assert not torch.allclose(batch[TEACHER_LOG_PROBS][0], torch.log_softmax(batch["logits"][0], -1), atol=1e-3)
    # f < 0 grows the KL instead: 1 + 2 e at f = -2 (the demo student's, session 32), the targets unchanged
    grow = PromptTeachers(
        {**algo, "teacher_sharpen": 0.0, "teacher_fade": -2.0}, bundle.objectives, "objectnav", env, 4, "cpu"
    )
    grow.annotate(batch)
    torch.testing.assert_close(batch[TEACHER_WEIGHT][:, 0], torch.tensor([2.6, 1.0, 1.8, 0.0]))
    torch.testing.assert_close(batch[TEACHER_LOG_PROBS][:3], torch.log_softmax(batch["logits"][:3], -1))
    # one f per objective: this teacher's objective at f = -4 (1 + 4 e), another's f leaves it alone
    for fade, weights in [
        ({"object_exploration": -4.0, "safety": 0.5}, [4.2, 1.0, 2.6, 0.0]),
        ({"safety": -4.0}, [1.0, 1.0, 1.0, 0.0]),  # an objective not named: f = 0
    ]:
        PromptTeachers(
            {**algo, "teacher_sharpen": 0.0, "teacher_fade": fade}, bundle.objectives, "objectnav", env, 4, "cpu"
        ).annotate(batch)
        torch.testing.assert_close(batch[TEACHER_WEIGHT][:, 0], torch.tensor(weights))
    env.close()


def test_guide_moves_the_target_away_from_the_base_by_the_prompts_excess(teacher, tmp_path):
    """``teacher_guide`` l: beyond the threshold the target is softmax(log pi_k + l e (log pi_k -
    log pi_base)), e = (w_k - m)/(1 - m); at m it is the teacher. The base (a promptable run) is shown
    the specialist's own fixed w (``teacher_base_prompt: teacher``, the default: the direction is what
    fine-tuning changed), or each sample's own w (``sample``). Its log-probs come from the same
    annotation with the base as the only teacher, shown that w."""
    base_run = tmp_path / "base"
    _train(base_run, *GRID, "collector.total_frames=128", "seed=3")
    base = base_run / "checkpoints" / "last.pt"
    bundle = load_policy(teacher)
    own = bundle.config["env"]["reward_weights"]["weights"]  # the fixture's specialist: fixed w, w read
    env = bundle.make_env(backend="grid", num_envs=2, max_steps=12)
    torch.manual_seed(0)
    batch = env.rollout(8, bundle.actor_critic.get_policy_operator(), break_when_any_done=False)
    w = torch.tensor([[0.025, 0.025, 0.025, 0.9, 0.025], [0.125, 0.125, 0.125, 0.5, 0.125]])
    batch.set("reward_weights", w[:, None].expand(2, batch.shape[1], 5).clone())
    names = bundle.objectives

    def alone(path, weights):  # a checkpoint's log-probs on the batch as the only teacher, shown ``weights``
        b = batch.clone()
        b.set("reward_weights", weights)
        PromptTeachers({"teachers": {"object_exploration": str(path)}}, names, "objectnav", env, 2, "cpu").annotate(b)
        return b[TEACHER_LOG_PROBS]

    lp_k = torch.log_softmax(batch["logits"], -1)
    at_own = alone(base, torch.tensor(own).expand_as(batch["reward_weights"]))
    at_sample = alone(base, batch["reward_weights"])
    assert not torch.allclose(at_own[0], at_sample[0], atol=1e-4)  # the base reads w: the two choices differ
    for mode, lp_b in (("teacher", at_own), ("sample", at_sample)):
        b = batch.clone()
        algo = {"teachers": {"object_exploration": str(teacher)}, "teacher_guide": 2.0, "teacher_base": str(base)}
        algo["teacher_base_prompt"] = mode
        t = PromptTeachers(algo, names, "objectnav", env, 2, "cpu")
        assert len(t.teachers) == 2 and t.teachers[t.base_of[3]][0] == -1  # the base, loaded after the teachers
        t.annotate(b)
        expected = torch.log_softmax(lp_k + 2.0 * 0.8 * (lp_k - lp_b), -1)
        torch.testing.assert_close(b[TEACHER_LOG_PROBS][0], expected[0], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(b[TEACHER_LOG_PROBS][1], lp_k[1], atol=1e-5, rtol=1e-5)
        assert b[TEACHER_MASK].all() and (b[TEACHER_WEIGHT] == 1).all()
    env.close()


def test_training_with_a_teacher_adds_its_kl_and_bad_teachers_are_named(teacher, tmp_path, capsys):
    run = tmp_path / "student"
    _train(
        run,
        *GRID,
        f"+algo.teachers.object_exploration={teacher}",
        "env.reward_weights.mode=fixed",  # every sample prioritises the teacher's objective: every update is taught
        "env.reward_weights.weights=[0.125,0.125,0.125,0.5,0.125]",
        "algo.teacher_coef_schedule=[[0,2.0],[64,2.0],[128,0.5]]",
        "algo.rollout_length=8",
        "collector.total_frames=128",
    )
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["train/teacher_coef"] for r in rows] == pytest.approx([2.0, 2.0, 2.0, 1.25])
    assert all(r["loss/teacher_kl"] > 0 for r in rows)  # the random student is not the teacher

    for override, message in [
        (f"+algo.teachers.safty={teacher}", "algo.teachers: 'safty' is not an objective of task 'objectnav'"),
        ("+algo.teachers.safety=/nonexistent/last.pt", "algo.teachers.safety: no checkpoint at /nonexistent/last.pt"),
        ("algo.teacher_min_weight=0", "algo.teacher_min_weight must lie in (0, 1], got 0"),
        ("algo.teacher_coef_schedule=[[0]]", "algo.teacher_coef_schedule must be [[frames, coef], ...]"),
        ("algo.teacher_blend_power=0", "algo.teacher_blend_power must be a finite number > 0, got 0"),
        ("algo.teacher_blend_power=nan", "algo.teacher_blend_power must be a finite number > 0, got nan"),
        ("algo.teacher_sharpen=-1", "algo.teacher_sharpen must be a finite number >= 0, got -1"),
        (
            "algo.teacher_fade=1.5",
            "algo.teacher_fade must be a finite number <= 1 or {objective: finite number <= 1}, got 1.5",
        ),
        (
            "algo.teacher_fade=-inf",
            "algo.teacher_fade must be a finite number <= 1 or {objective: finite number <= 1}, got -inf",
        ),
        ("algo.teacher_fade={safety:nan}", "algo.teacher_fade must be a finite number <= 1 or {objective: finite"),
        (
            f"+algo.teachers.safety={teacher} algo.teacher_fade={{safty:-1}}",
            "algo.teacher_fade: ['safty'] are not objectives",
        ),
        ("algo.teacher_guide=1", "algo.teacher_guide moves the targets of algo.teachers, and there are none"),
        (f"+algo.teachers.safety={teacher} algo.teacher_guide=1", "algo.teacher_guide needs algo.teacher_base"),
        (
            f"+algo.teachers.safety={teacher} algo.teacher_guide={{safty:1}} algo.teacher_base={teacher}",
            "algo.teacher_guide: ['safty'] are not objectives",
        ),
        (
            f"+algo.teachers.safety={teacher} algo.teacher_guide=1 algo.teacher_base={teacher}.missing",
            "algo.teacher_base: no checkpoint at",
        ),
        ("algo.teacher_base_prompt=own", "algo.teacher_base_prompt must be teacher or sample, got 'own'"),
        (
            "algo.teacher_blend=true algo.teacher_fade=0.5",
            "algo.teacher_sharpen, algo.teacher_fade and algo.teacher_guide grade",
        ),
    ]:
        with pytest.raises(SystemExit):
            _train(tmp_path / "bad", *GRID, *override.split(), "collector.total_frames=32")
        assert message in capsys.readouterr().err, override
        assert not (tmp_path / "bad" / "checkpoints").exists()
