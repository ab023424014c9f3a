"""``pbrl serve checkpoint=...`` serves the checkpoint's policy through ``load_policy`` (no warning)."""

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from fastapi.testclient import TestClient

from pbrl.cli import load_config
from pbrl.serve import create_app
from pbrl.serve.comparison import ComparisonSession
from pbrl.serve.policy_runner import load_served_policy
from pbrl.training.checkpoint import file_sha256, save_checkpoint


def test_checkpoint_policy_is_served(tmp_path):
    env = {"task": "fleenav", "resolution": 32, "max_steps": 5, "house": {"preset": "small", "seeds": [0]}, "seed": 0}
    untrained = load_served_policy(None, env)
    assert untrained.randomly_initialised and untrained.objectives == ("time_efficiency", "house_exploration", "safety")
    with torch.no_grad():
        for p in untrained.actor_critic.parameters():
            p.add_(0.5)
    path = save_checkpoint(
        tmp_path / "ckpt.pt",
        model=untrained.actor_critic,
        optimizer=None,
        counters={"frames": 1234},
        config={"env": env, "model": {}, "algo": {"reward_scale": 0.1, "objective_scales": [2.0, 1.0, 4.0]}},
    )
    cfg = load_config(
        "serve", [f"data_dir={tmp_path / 'data'}", f"checkpoint={path}", "env.resolution=32", "env.max_steps=5"]
    )
    app = create_app(cfg)
    served = app.state.pbrl.policy
    assert not served.randomly_initialised and served.task == "fleenav"
    # the comparison learners read the sums in the policy's training-reward units (s_k; reward_scale
    # 0.1 multiplies the task reward too, so it is not part of them)
    assert served.units.tolist() == pytest.approx([2.0, 1.0, 4.0]) and untrained.units is None
    session = SimpleNamespace(runner=SimpleNamespace(policy=served))
    sums = ComparisonSession._sums(session, [SimpleNamespace(sub_rewards=np.array([1.0, 2.0, -3.0]))])
    assert sums[0].tolist() == pytest.approx([2.0, 2.0, -12.0])
    for a, b in zip(served.actor_critic.parameters(), untrained.actor_critic.parameters()):
        assert torch.equal(a, b)
    status = TestClient(app, base_url="http://127.0.0.1").get("/api/status").json()
    assert status["warning"] is None and status["task"] == "fleenav" and status["step"] == 1234
    assert status["sha256"] == file_sha256(path) and len(status["objectives"]) == 3
    app.state.pbrl.runner.close()
