"""A checkpoint of a policy that observes only ``state`` (what ``pbrl train experiment=smoke`` or
cpu_quick make) is served with camera frames for the page: the env adds ``rgb`` beside ``state``
for display, and the three flows work on it."""

import time

import pytest
from fastapi.testclient import TestClient

from pbrl.cli import load_config
from pbrl.serve import create_app
from pbrl.serve.policy_runner import display_overrides
from pbrl.training.checkpoint import save_checkpoint

ENV = {
    "task": "objectnav",
    "obs_mode": "state",
    "resolution": 32,
    "max_steps": 6,
    "house": {"preset": "small", "seeds": [0]},
    "seed": 0,
}
MODEL = {"visual_encoder": {"name": "state_mlp"}, "recurrent": {"hidden_size": 16}}


def test_display_overrides():
    assert display_overrides({"obs_mode": "state"})["obs_mode"] == "rgb+state"
    assert "obs_mode" not in display_overrides({"obs_mode": "rgb+state"})
    assert "obs_mode" not in display_overrides({"obs_mode": "rgbd"})
    grid = display_overrides({"obs_mode": "state", "backend": "grid", "num_envs": 64, "sim_backend": "gpu"})
    assert grid["backend"] == "sapien" and grid["num_envs"] == 1 and grid["sim_backend"] is None
    assert grid["house"] == {"pool": None}


def _wait(client, url, done, timeout=180):
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = client.get(url).json()
        if done(v):
            return v
        time.sleep(0.2)
    raise AssertionError(f"{url} did not settle: {v}")


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    from pbrl.training.env_factory import build_actor_critic

    tmp = tmp_path_factory.mktemp("state-ckpt")
    model, _ = build_actor_critic({"env": ENV, "model": MODEL})
    path = save_checkpoint(
        tmp / "ckpt.pt", model=model, optimizer=None, counters={"frames": 64}, config={"env": ENV, "model": MODEL}
    )
    cfg = load_config(
        "serve",
        [
            f"data_dir={tmp / 'data'}",
            f"checkpoint={path}",
            "env.resolution=32",
            "env.max_steps=6",
            "compare.group_size=1",
            "compare.num_queries=1",
            "compare.active=false",
            "compare.num_particles=200",
            "behaviour.episodes=1",
            "demonstration.max_steps=5",
            "demonstration.num_starts=1",
        ],
    )
    app = create_app(cfg)
    yield app
    app.state.pbrl.jobs.close()
    app.state.pbrl.runner.close()


def test_state_policy_checkpoint_serves_all_three_flows(app):
    with TestClient(app, base_url="http://127.0.0.1") as c:
        status = c.get("/api/status").json()
        assert status["step"] == 64 and status["warning"] is None
        # demonstrate: the page gets camera frames although the policy sees only state
        v = c.post("/api/demo/reset", json={"seed": 1}).json()
        assert v["frame"].startswith("data:image/png;base64,") and v["steps"] == 0
        for action in ("MoveAhead", "RotateLeft"):
            v = c.post("/api/demo/step", json={"action": action}).json()
        assert v["steps"] == 2 and v["frame"].startswith("data:image/png")
        r = c.post("/api/demo/finish")
        assert r.status_code == 200, r.text
        job = _wait(c, f"/api/jobs/{r.json()['job']['id']}", lambda j: j["status"] in ("done", "error"))
        assert job["status"] == "done", job
        assert len(job["result"]["estimate"]["weights"]) == 5
        # compare: the query's trajectories come with GIFs of the camera
        c.post("/api/compare/start", json={"group_size": 1, "num_queries": 1, "active": False})
        v = _wait(c, "/api/compare/state", lambda s: s["status"] != "generating")
        assert v["status"] == "waiting", v
        gif = v["query"]["left"][0]["gif"]
        r = c.get(gif)
        assert r.status_code == 200 and r.content[:6] in (b"GIF89a", b"GIF87a")
        v = c.post("/api/compare/answer", json={"query": 0, "choice": "left"}).json()
        assert v["status"] == "done" and v["answers"] == ["left"]
        # instruct, then behaviour under its weights
        r = c.post("/api/instruct", json={"instruction": "be quick"})
        assert r.status_code == 200 and len(r.json()["weights"]) == 5
        job = c.post("/api/behaviour", json={"source": "instruct"}).json()
        job = _wait(c, f"/api/jobs/{job['id']}", lambda j: j["status"] in ("done", "error"))
        assert job["status"] == "done", job
        assert c.get(job["result"]["inferred"][0]["gif"]).status_code == 200
