"""``pbrl infer`` end to end: a comparison method on policy rollouts, language offline, demonstrations
from a file, bad input."""

import json
import warnings

import numpy as np
import pytest
import torch

from pbrl.cli import main
from pbrl.preferences.infer import load_demonstrations

warnings.filterwarnings("ignore", category=UserWarning)


def run(tmp_path, capsys, *overrides):
    out = tmp_path / "w.json"
    assert main(["infer", f"out={out}", *overrides]) == 0
    text = capsys.readouterr().out
    printed = json.loads(text[text.index("{\n") :])  # after any log lines
    saved = json.loads(out.read_text())
    assert printed["w"] == saved["w"] and printed["written_to"] == str(out)
    w = np.array(saved["w"])
    assert np.all(w >= 0) and w.sum() == pytest.approx(1.0, abs=1e-6)
    assert list(saved["weights"]) == saved["objectives"]
    return saved


def test_pairwise_on_policy_rollouts(tmp_path, capsys):
    saved = run(
        tmp_path,
        capsys,
        "method=pairwise",
        "scenario=urgent",
        "comparisons.num_queries=4",
        "comparisons.episode_steps=4",
        "comparisons.estimator=posterior_mean",
    )
    assert saved["method"] == "pairwise" and len(saved["w"]) == 5
    assert saved["metadata"]["policy"].startswith("random-init")
    assert "episodes of the policy" in saved["metadata"]["trajectories"]
    assert saved["metadata"]["scenario"]["key"] == "urgent"
    assert 0 < saved["metadata"]["scenario"]["cosine_similarity"] <= 1
    assert len(saved["uncertainty"]["std"]) == 5 and saved["metadata"]["num_queries"] == 4


def test_language_offline(tmp_path, capsys):
    saved = run(
        tmp_path,
        capsys,
        "method=language",
        "instruction='Find the mug quickly, I am in a hurry'",
        "language.variant=plain",
    )
    assert saved["method"] == "language" and saved["metadata"]["backend"].startswith("offline")
    assert saved["metadata"]["instruction"] == "Find the mug quickly, I am in a hurry"
    from pbrl.preferences.embedding_backend import EmbeddingBackend
    from pbrl.preferences.language import LanguageLearner

    direct = LanguageLearner(EmbeddingBackend(), variant="plain").fit("Find the mug quickly, I am in a hurry")
    np.testing.assert_allclose(saved["w"], direct.weights, atol=1e-12)


def test_demonstrations_from_a_pt_file(tmp_path, capsys):
    """The random-init policy of the config; demonstrations saved with torch.save (obs: state)."""
    from tensordict import TensorDict

    from pbrl.cli import load_config
    from pbrl.preferences.infer import Policy

    cfg = load_config("infer", [])
    policy = Policy(cfg, lazy=True)
    demo = policy.runner(5).run(np.full(5, 0.2), 1, seed=0)[0].trajectory
    assert isinstance(demo, TensorDict)
    path = tmp_path / "demos.pt"
    torch.save([demo, demo], path)
    saved = run(
        tmp_path,
        capsys,
        "method=demonstration",
        f"demonstrations={path}",
        "demonstration.num_starts=2",
        "demonstration.max_steps=5",
    )
    assert len(saved["uncertainty"]["std"]) == 5 and saved["metadata"]["num_queries"] == 2
    assert saved["metadata"]["data"] == str(path)


def test_bad_input(tmp_path, capsys):
    with pytest.raises(ValueError, match="unknown method 'guess'"):
        main(["infer", "method=guess", f"out={tmp_path / 'a.json'}"])
    with pytest.raises(ValueError, match=r"give scenario=<urgent\|"):
        main(["infer", "method=group", "comparisons.rollouts=synthetic", f"out={tmp_path / 'a.json'}"])
    with pytest.raises(ValueError, match="unknown scenario 'late'"):
        main(
            [
                "infer",
                "method=pairwise",
                "scenario=late",
                "comparisons.rollouts=synthetic",
                f"out={tmp_path / 'a.json'}",
            ]
        )
    with pytest.raises(ValueError, match="needs instruction"):
        main(["infer", "method=language", f"out={tmp_path / 'a.json'}"])
    for bad, message in (("num_candidates=0", "must be >= 1, got 0"), ("top_pairs=-1", "must be >= 0, got -1")):
        with pytest.raises(SystemExit) as stop:
            main(["infer", "method=group", "scenario=urgent", f"comparisons.{bad}", f"out={tmp_path / 'a.json'}"])
        assert stop.value.code == 2
        assert f"pbrl infer: comparisons.{bad.split('=')[0]} {message}" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="bad override"):
        main(["infer", "methd=pairwise"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="empty dataset"):
        load_demonstrations(empty)
    torch.save({"state": 1}, tmp_path / "x.pt")
    with pytest.raises(ValueError, match="not a TensorDict"):
        load_demonstrations(tmp_path / "x.pt")
    assert not (tmp_path / "a.json").exists()  # nothing half-written


def test_a_checkpoint_of_another_architecture(tmp_path):
    checkpoint = pytest.importorskip("pbrl.training.checkpoint")
    from pbrl.modules import make_actor_critic

    model = make_actor_critic({"visual_encoder": {"name": "state_mlp"}}, num_objectives=5, num_actions=6, state_dim=3)
    cfg = {
        "env": {"task": "objectnav", "obs_mode": "state", "house": {"preset": "small"}},
        "model": {"visual_encoder": {"name": "state_mlp"}},
    }
    path = checkpoint.save_checkpoint(
        tmp_path / "c.pt", model=model, optimizer=None, counters={"frames": 0}, config=cfg
    )
    with pytest.raises(checkpoint.CheckpointError, match="another architecture"):
        main(["infer", "method=demonstration", f"checkpoint={path}", "scenario=urgent", f"out={tmp_path / 'a.json'}"])
    assert not (tmp_path / "a.json").exists()


@pytest.mark.slow  # an rgb env and the small CNN: ~15 s on an idle 2-core machine
def test_demonstrations_round_trip_through_mcap(tmp_path):
    """Episodes recorded to MCAP (pbrl.data) are demonstrations: same Eq. 1 loss as the in-memory ones."""
    from pbrl.cli import load_config
    from pbrl.data import EpisodeRecorder
    from pbrl.preferences.demonstration import DemonstrationLearner
    from pbrl.preferences.infer import Policy

    cfg = load_config(
        "infer",
        [
            "random_policy.env.obs_mode=rgb",
            "random_policy.model.visual_encoder.name=small_cnn",
            "random_policy.model.recurrent.hidden_size=16",
        ],
    )
    policy = Policy(cfg, lazy=True)
    runner = policy.runner(6)
    episodes = [r.trajectory for r in runner.run(np.full(5, 0.2), 2, seed=0)]
    path = tmp_path / "demos.mcap"
    with EpisodeRecorder(path, task="objectnav", objectives=policy.objectives, image_format="png") as rec:
        for ep in episodes:
            rec.write_episode(ep)
    loaded = load_demonstrations(path, task="objectnav", objectives=policy.objectives)
    assert len(loaded) == 2
    learner = DemonstrationLearner(policy.actor_critic, num_starts=2, max_steps=3, progress=False)
    w = torch.tensor([[0.6, 0.1, 0.1, 0.1, 0.1]])
    torch.testing.assert_close(learner.loss(w, learner.prepare(loaded)), learner.loss(w, learner.prepare(episodes)))
    with pytest.raises(Exception, match="fleenav"):
        load_demonstrations(path, task="fleenav")


class _Evil:
    """A pickle that, when loaded unsafely, creates the file ``marker``."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        import pathlib

        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def test_a_malicious_pt_demonstration_is_refused_and_does_not_run(tmp_path, capsys):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil_demo.pt"
    torch.save([_Evil(marker)], evil)
    torch.load(evil, weights_only=False)  # the probe: an unsafe load does run it ...
    assert marker.exists()
    marker.unlink()
    out = tmp_path / "w.json"
    with pytest.raises(SystemExit) as e:  # ... pbrl infer refuses the file before building anything
        main(["infer", "method=demonstration", f"demonstrations={evil}", f"out={out}"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"pbrl infer: {evil} holds more than tensors") and "pathlib" in err[0]
    assert not marker.exists() and not out.exists()
    # and the loader itself, called directly, loads with weights_only=True: refused, not run
    from pbrl.preferences.infer import InferInputError

    with pytest.raises(InferInputError, match="a pickle can run code"):
        load_demonstrations(evil)
    assert not marker.exists()
    # a TensorDict episode still loads (tensors and TensorDicts are allowed)
    from tensordict import TensorDict

    ok = tmp_path / "ok.pt"
    torch.save([TensorDict({"action": torch.zeros(3, dtype=torch.int64)}, [3])], ok)
    assert load_demonstrations(ok)[0]["action"].shape == (3,)


def test_comparisons_read_trajectories_in_the_policys_training_reward_units(tmp_path, capsys):
    """comparisons.units=policy (and auto, the default, for a run with fixed units): user and learner see
    s_k · r_k, the checkpoint's units (not reward_scale); units=raw: the env's sums. The same episodes
    either way, so the two differ by exactly the units."""
    from pbrl.preferences.infer import Policy
    from pbrl.preferences.policy_rollouts import PolicyRollouts
    from tests.training.smoke import GRID, train_smoke

    run_dir = tmp_path / "run"
    scales = [2.0, 1.0, 1.0, 4.0, 0.5]
    train_smoke(run_dir, *GRID, "algo.reward_scale=0.5", f"algo.objective_scales={scales}")
    ckpt = run_dir / "checkpoints" / "last.pt"
    args = ["method=group", f"checkpoint={ckpt}", "scenario=urgent", "comparisons.num_queries=3"]
    args += ["comparisons.episode_steps=6", "comparisons.group_size=1"]
    saved = run(tmp_path, capsys, *args)
    units = saved["metadata"]["units"]
    assert units["mode"] == "policy (auto)"
    assert list(units["multipliers"].values()) == pytest.approx(scales)
    (tmp_path / "w.json").unlink()
    raw = run(tmp_path, capsys, *args, "comparisons.units=raw")["metadata"]["units"]
    assert raw["mode"] == "raw" and list(raw["multipliers"].values()) == [1.0] * 5

    cfg = {"checkpoint": str(ckpt), "task": "objectnav"}
    policy = Policy(cfg)
    w = np.full((2, 5), 0.2)
    plain = PolicyRollouts(policy.runner(6, num_envs=2), seed=3, progress=False)(w)
    scaled = PolicyRollouts(
        policy.runner(6, num_envs=2), seed=3, progress=False, units=policy.bundle.objective_units()
    )(w)
    assert np.abs(plain).sum() > 0
    np.testing.assert_allclose(scaled, plain * np.array(scales), rtol=1e-6)
    with pytest.raises(ValueError, match="units must be 5 finite numbers"):
        PolicyRollouts(policy.runner(6), units=[1.0, -1.0, 1.0, 1.0, 1.0])
    with pytest.raises(SystemExit) as stop:
        main(["infer", *args, "comparisons.units=scaled", f"out={tmp_path / 'x.json'}"])
    assert stop.value.code == 2 and not (tmp_path / "x.json").exists()
    assert "comparisons.units=scaled is not one of auto|policy|raw" in capsys.readouterr().err


def test_a_policy_without_fixed_units_is_refused_before_any_episode(tmp_path, capsys):
    """objective_advantage_norm runs have no fixed units: units=policy is one line, exit 2, nothing written;
    auto (the default) reads such a run's episodes in raw units instead, and one with fixed units in its own."""
    from pbrl.modules import make_actor_critic
    from pbrl.preferences.infer import _units_mode
    from pbrl.training.checkpoint import save_checkpoint

    model = make_actor_critic({"visual_encoder": {"name": "state_mlp"}}, num_objectives=5, num_actions=6, state_dim=3)
    cfg = {"env": {"task": "objectnav", "obs_mode": "state"}, "algo": {"objective_advantage_norm": True}}
    path = save_checkpoint(tmp_path / "c.pt", model=model, optimizer=None, counters={"frames": 0}, config=cfg)
    args = ["infer", "method=group", f"checkpoint={path}", "scenario=urgent", f"out={tmp_path / 'a.json'}"]
    args.append("comparisons.units=policy")
    with pytest.raises(SystemExit) as stop:
        main(args)
    assert stop.value.code == 2 and not (tmp_path / "a.json").exists()
    assert "no fixed units; use comparisons.units=raw" in capsys.readouterr().err
    assert _units_mode("auto", {"objective_advantage_norm": True})[0] == "raw"
    assert _units_mode("auto", {}) == ("policy", "policy (auto)")
    assert _units_mode("policy", None)[0] == "raw"  # no trained policy: no training reward to take units from
