"""``pbrl serve`` as an attacker or a careless user would meet it: remote binding needs
allow_remote + a token and every request is checked, the Host header is checked (DNS rebinding),
bodies are limited, the job queue and the caches are bounded, and concurrent session saves leave
exactly one intact session."""

import json
import os
import subprocess
import sys
import threading
import time
from types import SimpleNamespace

import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from pbrl.cli import load_config
from pbrl.serve import create_app
from pbrl.serve.app import check_serve_config
from pbrl.serve.jobs import JobBoard, JobQueueFull
from pbrl.serve.media import prune_files
from pbrl.serve.policy_runner import PolicyRunner, ServedPolicy
from pbrl.serve.security import ServeConfigError, access_token, is_loopback
from tests.serve.conftest import SERVE_OVERRIDES, wait_compare

TOKEN = "s3cret-token-of-the-test-0123"


# ----------------------------------------------------------------------------- remote binding
def test_non_loopback_host_needs_allow_remote_and_then_a_token(tmp_path):
    for host in ("127.0.0.1", "::1", "localhost", "127.0.0.2"):
        assert is_loopback(host) and access_token(host, False, None) is None
    for host in ("0.0.0.0", "::", "192.168.1.5", "example.org"):
        assert not is_loopback(host)
        with pytest.raises(ServeConfigError, match="allow_remote=true"):
            access_token(host, False, None)
        generated = access_token(host, True, None)
        assert len(generated) >= 30 and generated != access_token(host, True, None)
    assert access_token("0.0.0.0", True, TOKEN) == TOKEN
    with pytest.raises(ServeConfigError, match="at least 16"):
        access_token("0.0.0.0", True, "short")
    cfg = load_config("serve", [f"data_dir={tmp_path / 'd'}", "host=0.0.0.0"])
    with pytest.raises(ServeConfigError, match="without authentication"):
        create_app(cfg)
    assert not (tmp_path / "d").exists()  # refused before anything was built or written


def test_pbrl_serve_on_all_interfaces_is_refused_in_one_line(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "pbrl.cli", "serve", "host=0.0.0.0", f"data_dir={tmp_path / 'd'}"],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PBRL_DEBUG": ""},
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert (
        len(lines) == 1 and lines[0].startswith("pbrl serve: host=0.0.0.0 would serve") and "allow_remote" in lines[0]
    )
    assert not (tmp_path / "d").exists()


@pytest.fixture()
def token_app(server, tmp_path):
    """A second app on the test server's runner, with an access token, driven in-process."""
    cfg = load_config(
        "serve",
        [f"data_dir={tmp_path / 'data'}", "host=0.0.0.0", "allow_remote=true", f"token={TOKEN}", *SERVE_OVERRIDES],
    )
    app = create_app(cfg, runner=server[2].state.pbrl.runner)
    assert app.state.token == TOKEN
    yield app
    app.state.pbrl.jobs.close()


def test_every_request_needs_the_token(token_app):
    with TestClient(token_app, base_url="http://127.0.0.1") as c:
        for path in ("/", "/api/status", "/static/app.js", "/data/x.json"):
            r = c.get(path)
            assert r.status_code == 401, (path, r.status_code)
            assert "access token" in r.json()["detail"]
        r = c.post("/api/instruct", json={"instruction": "be quick"})
        assert r.status_code == 401
        assert c.get("/api/status", headers={"Authorization": "Bearer wrong-token-xxxxxxxxxxxx"}).status_code == 403
        assert c.get("/api/status", params={"token": "nope"}).status_code == 403
        r = c.get("/api/status", headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 200 and r.json()["task"] == "objectnav"
        assert "set-cookie" not in r.headers
    with TestClient(token_app, base_url="http://127.0.0.1") as c:  # the printed link: token in the URL
        r = c.get("/", params={"token": TOKEN})
        assert r.status_code == 200
        cookie = r.headers["set-cookie"]
        assert "HttpOnly" in cookie and "SameSite=Strict" in cookie
        assert c.get("/api/status").status_code == 200  # the page's own requests carry the cookie


# ----------------------------------------------------------------------------- Host header
def test_foreign_host_header_is_refused_even_on_loopback(server, client):
    assert client.get("/api/status").status_code == 200
    for host in ("evil.example", "evil.example:8000", "127.0.0.1.evil.example"):
        r = client.get("/api/status", headers={"Host": host})
        assert r.status_code == 400, host
    assert client.get("/api/status", headers={"Host": "localhost"}).status_code == 200


# ----------------------------------------------------------------------------- body size
def test_body_over_the_limit_gets_413(client):
    big = json.dumps({"instruction": "x" * (2 << 20)})
    r = client.post("/api/instruct", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and "too large" in r.json()["detail"]

    def chunks():  # no Content-Length: counted while it streams in
        for _ in range(2 << 10):
            yield b"x" * 1024

    r = client.post("/api/instruct", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    huge = {"source": "custom", "weights": [0.5] * 2_000_000}
    r = client.post("/api/behaviour", json=huge)
    assert r.status_code == 413 and len(r.content) < 1000


def test_weights_are_validated_without_echoing_them(client):
    r = client.post("/api/behaviour", json={"source": "custom", "weights": [1e308, 1e308, 1e308, 1e308, 1e308]})
    assert r.status_code == 400 and "finite sum" in r.json()["detail"]
    r = client.post("/api/behaviour", json={"source": "custom", "weights": [0.1] * 5000})
    assert r.status_code == 422 and len(r.content) < 1000
    r = client.post("/api/behaviour", json={"source": "custom", "weights": [0.2, 0.2, 0.2, 0.2]})
    assert r.status_code == 400 and "5 non-negative" in r.json()["detail"]


# ----------------------------------------------------------------------------- jobs, caches, media
def test_job_board_is_bounded_and_forgets_old_jobs():
    threads_before = {t.ident for t in threading.enumerate()}
    board = JobBoard(max_pending=2, keep_finished=3)
    gate = threading.Event()
    running = [board.start("slow", 1, lambda job: gate.wait(30)) for _ in range(2)]
    with pytest.raises(JobQueueFull, match="busy"):
        board.start("slow", 1, lambda job: None)
    gate.set()
    deadline = time.time() + 30
    while board.pending() and time.time() < deadline:
        time.sleep(0.01)
    assert [j.view()["status"] for j in running] == ["done", "done"]
    ids = []
    for i in range(8):
        job = board.start("quick", 1, lambda job, i=i: i)
        ids.append(job.id)
        while not job.finished:
            time.sleep(0.005)
    time.sleep(0.05)
    assert len(board) <= 3
    assert board.get(ids[-1]).view()["result"] == 7
    with pytest.raises(KeyError, match="forgotten"):
        board.get(running[0].id)
    threads = [t for t in threading.enumerate() if t.name.startswith("pbrl-job") and t.ident not in threads_before]
    assert len(threads) == 1  # one worker thread for 11 jobs, not one per job
    board.close()


def test_server_answers_429_when_the_queue_is_full(server, client):
    board = server[2].state.pbrl.jobs
    gate = threading.Event()
    blockers = []
    try:
        while True:
            try:
                blockers.append(board.start("blocker", 1, lambda job: gate.wait(60)))
            except JobQueueFull:
                break
        assert len(blockers) == board.max_pending
        r = client.post("/api/behaviour", json={"source": "custom", "weights": [0.2] * 5})
        assert r.status_code == 429 and "busy" in r.json()["detail"]
    finally:
        gate.set()
    deadline = time.time() + 30
    while board.pending() and time.time() < deadline:
        time.sleep(0.05)
    r = client.post("/api/behaviour", json={"source": "custom", "weights": [0.2] * 5})
    assert r.status_code == 200


def test_rollout_cache_is_a_bounded_lru():
    policy = ServedPolicy(SimpleNamespace(get_policy_operator=lambda: None), "objectnav", ("a", "b"), make_env=None)
    runner = PolicyRunner(policy, cache_size=3)
    calls = []
    runner._rollout = lambda w, seed: calls.append(seed) or SimpleNamespace(seed=seed)
    w = np.array([0.5, 0.5])
    for seed in range(5):
        runner.rollout(w, seed)
    assert runner.cached() == 3 and calls == [0, 1, 2, 3, 4]
    runner.rollout(w, 2)  # a hit: now most recently used
    runner.rollout(w, 5)  # evicts 3, the least recently used
    assert calls == [0, 1, 2, 3, 4, 5]
    runner.rollout(w, 3)
    assert calls[-1] == 3 and runner.cached() == 3
    runner.rollout(w, 2)
    assert calls[-1] == 3  # 2 was kept
    runner._executor.shutdown()


def test_old_gifs_are_pruned(tmp_path, server, client):
    for i in range(30):
        f = tmp_path / f"{i:02d}.gif"
        f.write_bytes(b"GIF89a")
        os.utime(f, ns=(i * 10**9, i * 10**9))
    (tmp_path / ".partial.gif").write_bytes(b"")
    assert prune_files(tmp_path, keep=10) == 20
    assert sorted(p.name for p in tmp_path.glob("[0-9]*.gif")) == [f"{i:02d}.gif" for i in range(20, 30)]
    assert (tmp_path / ".partial.gif").exists()  # a file being written is left alone
    # the server keeps at most media.max_files GIFs
    state = server[2].state.pbrl
    rollouts = state.folder.resolve("cache/rollouts")
    rollouts.mkdir(parents=True, exist_ok=True)
    for i in range(40):
        (rollouts / f"old{i:02d}.gif").write_bytes(b"GIF89a")
        os.utime(rollouts / f"old{i:02d}.gif", ns=(i * 10**9, i * 10**9))
    state.cfg["media"]["max_files"] = 16
    try:
        job = client.post("/api/behaviour", json={"source": "custom", "weights": [0.3, 0.1, 0.2, 0.2, 0.2]}).json()
        deadline = time.time() + 120
        while job["status"] in ("queued", "running") and time.time() < deadline:
            time.sleep(0.2)
            job = client.get(f"/api/jobs/{job['id']}").json()
        assert job["status"] == "done", job
        gifs = list(rollouts.glob("*.gif"))
        assert len(gifs) <= 16
        for t in job["result"]["inferred"] + job["result"]["uniform"]:
            assert client.get(t["gif"]).status_code == 200  # the new ones are kept
    finally:
        state.cfg["media"]["max_files"] = 512


# ----------------------------------------------------------------------------- concurrent saves
def test_twenty_concurrent_saves_leave_one_intact_session(server, client):
    v = client.post("/api/compare/start", json={"group_size": 1, "num_queries": 2, "active": False}).json()
    for i in range(2):
        v = wait_compare(client)
        assert v["status"] == "waiting", v
        assert client.post("/api/compare/answer", json={"query": i, "choice": "right"}).status_code == 200
    barrier = threading.Barrier(20)
    codes = []

    def save():
        with httpx.Client(base_url=server[0], timeout=120) as c:
            barrier.wait()
            codes.append(c.post("/api/save/session", json={"name": "race"}).status_code)

    threads = [threading.Thread(target=save) for _ in range(20)]
    [t.start() for t in threads]
    [t.join() for t in threads]
    assert sorted(codes) == [200] + [409] * 19
    folder = server[1] / "sessions" / "race"
    assert sorted(p.name for p in folder.iterdir()) == ["comparisons.mcap", "labels.json"]  # no temp files
    rec = json.loads((folder / "labels.json").read_text())
    assert [c["label"] for c in rec["comparisons"]] == ["right", "right"]
    from pbrl.data.mcap_reader import EpisodeDataset

    episodes = list(EpisodeDataset(folder / "comparisons.mcap", task="objectnav", decode_images=True))
    assert len(episodes) == 4  # 2 answers x 2 groups x M=1, every one readable to its end
    sums = np.stack([ep["next", "sub_rewards"].sum(0).double().numpy() for ep in episodes])
    expected = np.stack(
        [np.asarray(c[k][0]) for c in rec["comparisons"] for k in ("sub_rewards_first", "sub_rewards_second")]
    )
    np.testing.assert_allclose(sums, expected, atol=1e-5)


def test_serve_config_is_checked_before_anything_is_built(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    for override, message in (
        (f"data_dir={blocker / 'sub'}", "not writable"),
        ("port=99999", "port"),
        ("max_body_bytes=10", "max_body_bytes"),
        ("jobs.max_pending=0", "jobs.max_pending"),
        (f"checkpoint={tmp_path / 'missing.pt'}", "does not exist"),
    ):
        cfg = load_config("serve", [f"data_dir={tmp_path / 'd'}", override])
        with pytest.raises((ValueError, OSError), match=message):
            check_serve_config(cfg)


def test_remote_bind_answers_other_addresses_only_with_the_token(server, tmp_path):
    """A real uvicorn on 0.0.0.0, reached through this machine's own non-loopback address."""
    import ipaddress

    import uvicorn

    from pbrl.serve.security import local_names
    from tests.serve.conftest import _free_port

    addresses = [n for n in local_names() if _is_ipv4(n) and not ipaddress.ip_address(n).is_loopback]
    if not addresses:
        pytest.skip("this machine has no non-loopback IPv4 address")
    port = _free_port()
    cfg = load_config(
        "serve",
        [
            f"data_dir={tmp_path / 'data'}",
            "host=0.0.0.0",
            "allow_remote=true",
            f"token={TOKEN}",
            f"port={port}",
            *SERVE_OVERRIDES,
        ],
    )
    app = create_app(cfg, runner=server[2].state.pbrl.runner)
    srv = uvicorn.Server(uvicorn.Config(app, host="0.0.0.0", port=port, log_level="warning"))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    try:
        deadline = time.time() + 30
        while not srv.started and time.time() < deadline:
            time.sleep(0.05)
        url = f"http://{addresses[0]}:{port}/api/status"
        assert httpx.get(url, timeout=30).status_code == 401
        assert httpx.get(url, headers={"Authorization": f"Bearer {TOKEN}"}, timeout=30).status_code == 200
        assert (
            httpx.get(url, headers={"Authorization": f"Bearer {TOKEN}", "Host": "evil.example"}, timeout=30).status_code
            == 400
        )
    finally:
        srv.should_exit = True
        thread.join(10)
        app.state.pbrl.jobs.close()


def _is_ipv4(name: str) -> bool:
    import ipaddress

    try:
        return ipaddress.ip_address(name).version == 4
    except ValueError:
        return False


def test_a_replaced_comparison_stops_rolling_out(server):
    from pbrl.serve.comparison import ComparisonSession

    gate, calls = threading.Event(), []

    class SlowRunner:
        objectives = ("a", "b", "c")
        num_objectives = 3

        def rollout(self, w, seed):
            calls.append(seed)
            gate.wait(30)
            return SimpleNamespace(sub_rewards=np.zeros(3))

    session = ComparisonSession(
        SlowRunner(), server[2].state.pbrl.group_learner(), group_size=4, num_queries=2, active=False
    )
    session.start()
    deadline = time.time() + 10
    while not calls and time.time() < deadline:
        time.sleep(0.01)
    session.cancel()  # what /api/compare/start does to the session it replaces
    gate.set()
    session.wait(10)
    assert not session._thread.is_alive()
    assert len(calls) == 1  # not the 2 x M = 8 rollouts of a query nobody will see
