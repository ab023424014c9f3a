"""One real ``pbrl serve`` app for the serve tests: uvicorn on a free port in a thread, a tiny env
(small house preset, 32x32 camera, 10-step episodes), a randomly initialised policy, M=1, N=2."""

import shutil
import socket
import threading
import time

import httpx
import pytest

from pbrl.cli import load_config

SERVE_OVERRIDES = [
    "env.resolution=32",
    "env.max_steps=10",
    "compare.group_size=1",
    "compare.num_queries=2",
    "compare.active=false",
    "compare.stop_std=1.0",
    "compare.num_particles=500",
    "behaviour.episodes=1",
    "demonstration.max_steps=15",
    "demonstration.num_starts=2",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    """(base URL, data folder path, app) of a running server; stopped at the end of the session."""
    import uvicorn

    from pbrl.serve import create_app

    data_dir = tmp_path_factory.mktemp("serve-data")
    port = _free_port()
    cfg = load_config("serve", [f"data_dir={data_dir}", f"port={port}", *SERVE_OVERRIDES])
    app = create_app(cfg)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.time() + 60
    while not server.started:
        if time.time() > deadline or not thread.is_alive():
            raise RuntimeError("the test server did not start")
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}", data_dir, app
    server.should_exit = True
    thread.join(10)
    app.state.pbrl.runner.close()


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server[0], timeout=120) as c:
        yield c


def wait_compare(client, until=lambda v: v["status"] != "generating", timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = client.get("/api/compare/state").json()
        if until(v):
            return v
        time.sleep(0.2)
    raise AssertionError(f"comparison state did not settle: {v}")


def chromium_path() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


RECORD_OVERRIDES = ["policy=scripted", "env.house.preset=small", "env.resolution=32", "env.max_steps=8"]


@pytest.fixture(scope="session")
def recorded_dataset(tmp_path_factory):
    """An MCAP dataset of 6 episodes from ``pbrl record`` (scripted policy, camera frames, small houses)."""
    from pbrl.cli import main

    out = tmp_path_factory.mktemp("recorded") / "episodes.mcap"
    assert main(["record", "episodes=6", f"out={out}", *RECORD_OVERRIDES]) == 0
    return out
