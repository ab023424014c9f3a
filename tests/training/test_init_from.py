"""Fine-tuning (``init_from``): weights start from a checkpoint, the rest starts fresh; bad files are named.

And a promptable teacher fine-tuned at one fixed prompt is shown that prompt, not the student's."""

from pathlib import Path

import pytest
import torch

from pbrl.training.checkpoint import load_checkpoint, load_policy
from pbrl.training.distillation import TEACHER_LOG_PROBS, TEACHER_MASK, PromptTeachers
from tests.training.smoke import GRID
from tests.training.smoke import train_smoke as _train

OBJECT_ROW = [0.125, 0.125, 0.125, 0.5, 0.125]


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("base") / "run"
    _train(run, *GRID, "collector.total_frames=256", "seed=3")
    return run / "checkpoints" / "last.pt"


def _max_diff(a: dict, b: dict) -> float:
    return max((a[k].float() - b[k].float()).abs().max().item() for k in a)


def test_init_from_starts_from_the_checkpoints_weights_with_fresh_counters(base, tmp_path):
    start = load_checkpoint(base)["model"]
    # a learning rate of ~0 keeps the weights where they started: the run's checkpoint is the base's
    tuned = _train(tmp_path / "tuned", *GRID, f"init_from={base}", "algo.lr=1e-12", "collector.total_frames=128")
    assert tuned["frames"] == 128  # its own counters, not the base's 256 + 128
    assert _max_diff(load_checkpoint(tmp_path / "tuned" / "checkpoints" / "last.pt")["model"], start) < 1e-6
    # the same run without init_from starts from its own initialisation, far from the base's weights
    _train(tmp_path / "fresh", *GRID, "algo.lr=1e-12", "collector.total_frames=128")
    assert _max_diff(load_checkpoint(tmp_path / "fresh" / "checkpoints" / "last.pt")["model"], start) > 1e-2


def test_init_from_refuses_a_missing_file_and_another_architecture(base, tmp_path, capsys):
    spec = tmp_path / "spec"
    _train(spec, *GRID, "baseline=prioritized", "baseline.objective=3", "collector.total_frames=64")
    for init, message in [
        (tmp_path / "nothing.pt", f"init_from: no checkpoint at {tmp_path / 'nothing.pt'}"),
        (spec / "checkpoints" / "last.pt", "is another architecture"),  # no weight encoder
    ]:
        with pytest.raises(SystemExit):
            _train(tmp_path / "bad", *GRID, f"init_from={init}", "collector.total_frames=32")
        assert message in capsys.readouterr().err, init
        assert not (tmp_path / "bad" / "checkpoints").exists()


def test_a_promptable_teacher_tuned_at_one_prompt_is_run_at_that_prompt(base, tmp_path):
    """Its log-probabilities on a batch of other object-prioritising prompts are those of its own
    rollout at the prompt it was trained at (and differ from what it would do at the batch's w)."""
    run = tmp_path / "fixed"
    _train(
        run,
        *GRID,
        f"init_from={base}",
        "env.reward_weights.mode=fixed",
        f"env.reward_weights.weights=[{','.join(map(str, OBJECT_ROW))}]",
        "collector.total_frames=64",
    )
    teacher = run / "checkpoints" / "last.pt"
    # a few updates leave the action head near zero, so w hardly shows in the logits: sharpen the head
    # (in the file, as a trained teacher would be) so that running it at another w is visibly different
    ck = torch.load(teacher, weights_only=True)
    model = load_policy(teacher).actor_critic
    names = {id(p): n for n, p in model.named_parameters()}
    for p in model.get_policy_head().parameters():
        ck["model"][names[id(p)]] = ck["model"][names[id(p)]] * 300
    torch.save(ck, teacher)
    bundle = load_policy(teacher)
    env = bundle.make_env(backend="grid", num_envs=4, max_steps=12)
    assert bundle.config["env"]["reward_weights"]["weights"] == OBJECT_ROW  # make_env keeps the fixed prompt
    torch.manual_seed(0)
    ref = env.rollout(16, bundle.actor_critic.get_policy_operator(), break_when_any_done=False)
    teachers = PromptTeachers(
        {"teachers": {"object_exploration": str(teacher)}, "teacher_min_weight": 0.5},
        bundle.objectives,
        "objectnav",
        env,
        4,
        "cpu",
    )
    batch = ref.clone()
    other = torch.tensor([0.05, 0.05, 0.1, 0.7, 0.1])  # prioritises objects too, but is not its prompt
    batch.set("reward_weights", other.expand_as(batch["reward_weights"]).clone())
    teachers.annotate(batch)
    assert batch[TEACHER_MASK].all()
    torch.testing.assert_close(batch[TEACHER_LOG_PROBS], torch.log_softmax(ref["logits"], -1), atol=1e-5, rtol=1e-5)
    at_other = batch.clone()
    at_other.set("recurrent_state", torch.zeros_like(at_other["recurrent_state"]))
    at_other = at_other[:, :1]  # first step: zero state, so only w differs
    with torch.no_grad():
        logits = bundle.actor_critic.get_policy_operator()(at_other)["logits"]
    # 100x the tolerance of the match above: without the override the annotation would be this one
    assert (torch.log_softmax(logits, -1) - batch[TEACHER_LOG_PROBS][:, :1]).abs().max() > 1e-3
    env.close()
