"""One real ``pbrl serve`` app for the serve tests: uvicorn on a free port in a thread, a tiny env
(small house preset, 32x32 camera, 10-step episodes), a randomly initialised policy, M=1, N=2."""

import contextlib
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
    from pbrl.serve import create_app

    data_dir = tmp_path_factory.mktemp("serve-data")
    port = _free_port()
    cfg = load_config("serve", [f"data_dir={data_dir}", f"port={port}", *SERVE_OVERRIDES])
    app = create_app(cfg)
    with running(app, port) as url:
        yield url, data_dir, app


@contextlib.contextmanager
def running(app, port: int):
    """Serve ``app`` with uvicorn on 127.0.0.1:``port`` in a thread; yields the base URL. On exit the
    server stops and the app's job queue and policy runner are closed."""
    import uvicorn

    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.time() + 60
    while not server.started:
        if time.time() > deadline or not thread.is_alive():
            raise RuntimeError("the test server did not start")
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(10)
        app.state.pbrl.jobs.close()
        app.state.pbrl.runner.close()


@contextlib.contextmanager
def chromium_page(url: str):
    """A headless Chromium page on ``url``, once the app says it is ready (``body[data-ready='1']``)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), headless=True)
        try:
            pg = browser.new_page()
            pg.set_default_timeout(120_000)
            pg.goto(url + "/")
            pg.wait_for_selector("body[data-ready='1']")
            yield pg
        finally:
            browser.close()


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server[0], timeout=120) as c:
        yield c


def wait_state(client, path: str, until=lambda v: v["status"] != "generating", timeout=120, poll=0.2):
    """Poll the JSON state at ``path`` until ``until`` holds; fail the test after ``timeout`` seconds."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = client.get(path).json()
        if until(v):
            return v
        time.sleep(poll)
    raise AssertionError(f"{path} did not settle: {v}")


def wait_compare(client, until=lambda v: v["status"] != "generating", timeout=120):
    return wait_state(client, "/api/compare/state", until, timeout)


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
