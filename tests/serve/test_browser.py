"""The three flows of ``pbrl serve`` driven in a real headless Chromium (Debian's package, through
Playwright's executablePath): keys pressed, buttons clicked, weights appear, files saved."""

import json

import numpy as np
import pytest

from pbrl.envs.tasks.navigation import ACTIONS
from tests.serve.conftest import chromium_page, chromium_path

CHROMIUM = chromium_path()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install -y chromium, or scripts/setup.sh)"
)


@pytest.fixture(scope="module")
def page(server):
    with chromium_page(server[0]) as pg:
        yield pg


def _weights(pg, selector):
    rows = pg.locator(f"{selector} table.weights tr")
    return [float(rows.nth(i).locator("td.value").text_content().split("±")[0]) for i in range(rows.count())]


def test_random_policy_warning_is_visible(page):
    assert page.locator("#warning").is_visible()
    assert "randomly initialised" in page.locator("#warning").text_content()


def test_demonstrate_with_the_keyboard(page, server):
    page.click("#tab-demonstrate")
    page.click("#demo-start")
    page.wait_for_selector("#demo-info[data-steps='0']")
    first_frame = page.get_attribute("#demo-frame", "src")
    keys = ["ArrowUp", "ArrowLeft", "w", "ArrowUp"]
    for i, key in enumerate(keys, 1):
        page.keyboard.press(key)
        page.wait_for_selector(f"#demo-info[data-steps='{i}']")
    assert page.get_attribute("#demo-frame", "src") != first_frame  # the camera view updated
    points = page.get_attribute("#demo-map svg polyline", "points").split()
    assert len(points) == len(keys) + 1  # the map path grew with each step
    page.click("#demo-finish")
    page.wait_for_selector("#demo-estimate table.weights tr >> nth=4")
    w = _weights(page, "#demo-estimate")
    assert len(w) == 5 and abs(sum(w) - 1) < 0.01
    # the demonstration is on disk as MCAP with the actions that were pressed
    from pbrl.data.mcap_reader import EpisodeDataset

    (ep,) = list(EpisodeDataset(server[1] / "demonstrations" / "demo-000.mcap", task="objectnav"))
    assert ep["action"].tolist() == [ACTIONS.index(a) for a in ("MoveAhead", "RotateLeft", "LookUp", "MoveAhead")]
    assert ep["rgb"].shape[-3:] == (32, 32, 3)


def test_compare_two_groups(page, server):
    page.click("#tab-compare")
    page.fill("#cmp-m", "1")
    page.fill("#cmp-n", "2")
    page.uncheck("#cmp-active")
    page.click("#cmp-start")
    page.wait_for_selector("#ans-left:enabled")
    for side in ("left", "right"):  # videos and top-down paths on both sides
        assert page.locator(f"#cmp-{side} img.video").count() == 1
        assert page.locator(f"#cmp-{side} svg polyline").count() == 1
    page.click("#ans-left")
    page.wait_for_selector("#cmp-status[data-answers='1']")
    page.wait_for_selector("#cmp-estimate table.weights tr >> nth=4")
    assert "±" in page.locator("#cmp-estimate table.weights td.value").first.text_content()  # uncertainty shown
    page.wait_for_selector("#ans-skip:enabled")
    page.click("#ans-skip")
    page.wait_for_selector("#cmp-status[data-status='done']")
    assert "N = 2" in page.locator("#cmp-status").text_content()
    rec = json.loads((server[1] / "sessions" / "autosave" / "labels.json").read_text())
    assert [c["label"] for c in rec["comparisons"]] == ["left", "cant_tell"]


def test_instruct_then_behaviour_save_and_reload(page, server):
    page.click("#tab-instruct")
    page.fill("#instr-text", "Stay safe and keep away from obstacles.")
    page.click("#instr-go")
    page.wait_for_selector("#instr-estimate table.weights tr >> nth=4")
    w = _weights(page, "#instr-estimate")
    assert abs(sum(w) - 1) < 0.01 and int(np.argmax(w)) == 4  # safety
    assert "offline" in page.locator("#instr-rationale").text_content()

    page.click("#tab-results")
    page.select_option("#beh-source", "instruct")
    page.click("#beh-go")
    page.wait_for_selector("#beh-uniform img.video")
    assert page.locator("#beh-inferred img.video").count() == 1
    assert page.locator("#beh-inferred svg polyline").count() == 1
    page.fill("#save-name", "safety")
    page.click("#save-weights")
    page.wait_for_selector("#files li")
    saved = json.loads((server[1] / "weights" / "safety.json").read_text())
    np.testing.assert_allclose(list(saved["weights"].values()), w, atol=1e-3)
    page.fill("#session-name", "browser")
    page.click("#save-session")
    page.wait_for_selector("#files li >> nth=2")
    assert (server[1] / "sessions" / "browser" / "labels.json").is_file()
    assert (server[1] / "sessions" / "browser" / "comparisons.mcap").is_file()
    page.fill("#load-path", "sessions/browser/labels.json")
    page.click("#load-session")
    page.wait_for_selector("#message:has-text('reloaded')")
    assert "1 instructions" in page.locator("#message").text_content()


def test_user_text_is_never_html(page):
    page.click("#tab-results")
    evil = '<img src=x onerror="window.__pwned=1">'
    page.fill("#load-path", evil)
    page.click("#load-session")
    page.wait_for_selector("#message.error")
    assert evil in page.locator("#message").text_content()  # shown as text
    assert page.locator("#message img").count() == 0
    assert page.evaluate("window.__pwned") is None
