"""Chromium drives Demonstrate, Compare and Instruct on a checkpoint that ``pbrl train`` made for a
policy observing only ``state`` (the smoke preset): the page still gets camera frames and GIFs."""

import pytest

from pbrl.cli import load_config
from pbrl.cli import main as pbrl
from tests.serve.conftest import _free_port, chromium_page, chromium_path, running

CHROMIUM = chromium_path()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install -y chromium, or scripts/setup.sh)"
)


@pytest.fixture(scope="module")
def state_server(tmp_path_factory):
    from pbrl.serve import create_app
    from pbrl.training.checkpoint import load_checkpoint

    tmp = tmp_path_factory.mktemp("state-browser")
    pbrl(
        [
            "train",
            "experiment=smoke",
            f"hydra.run.dir={tmp / 'run'}",
            "collector.total_frames=32",
            "logging.progress=false",
            "logging.wandb=false",
        ]
    )
    ckpt = tmp / "run" / "checkpoints" / "last.pt"
    assert load_checkpoint(ckpt)["config"]["env"]["obs_mode"] == "state"
    port = _free_port()
    cfg = load_config(
        "serve",
        [
            f"data_dir={tmp / 'data'}",
            f"checkpoint={ckpt}",
            f"port={port}",
            "env.resolution=32",
            "env.max_steps=8",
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
    with running(app, port) as url:
        yield url, tmp / "data"


def test_state_checkpoint_in_the_browser(state_server):
    with chromium_page(state_server[0]) as page:
        assert not page.locator("#warning").is_visible()  # a checkpoint, not a random policy
        # demonstrate with the keyboard: the camera view updates
        page.click("#tab-demonstrate")
        page.click("#demo-start")
        page.wait_for_selector("#demo-info[data-steps='0']")
        first = page.get_attribute("#demo-frame", "src")
        assert first.startswith("data:image/png")
        for i, key in enumerate(["ArrowLeft", "ArrowUp"], 1):
            page.keyboard.press(key)
            page.wait_for_selector(f"#demo-info[data-steps='{i}']")
        assert page.get_attribute("#demo-frame", "src") != first
        page.click("#demo-finish")
        page.wait_for_selector("#demo-estimate table.weights tr >> nth=4")
        # compare: videos of the camera on both sides
        page.click("#tab-compare")
        page.fill("#cmp-m", "1")
        page.fill("#cmp-n", "1")
        page.uncheck("#cmp-active")
        page.click("#cmp-start")
        page.wait_for_selector("#ans-left:enabled")
        for side in ("left", "right"):
            assert page.locator(f"#cmp-{side} img.video").count() == 1
        page.click("#ans-right")
        page.wait_for_selector("#cmp-status[data-status='done']")
        # instruct
        page.click("#tab-instruct")
        page.fill("#instr-text", "Be quick, time matters most.")
        page.click("#instr-go")
        page.wait_for_selector("#instr-estimate table.weights tr >> nth=4")
    assert (state_server[1] / "demonstrations" / "demo-000.mcap").is_file()
