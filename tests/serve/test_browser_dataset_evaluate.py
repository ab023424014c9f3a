"""Chromium drives ``pbrl serve dataset=<recorded episodes>``: labelling pairs of the dataset's
episodes in the Compare tab (the autosaved labels file gives ``pbrl infer`` the page's estimate), and
the Evaluate tab answered by the simulated judge, its win-rate table checked against a hand count."""

import json

import httpx
import numpy as np
import pytest

from pbrl.cli import load_config
from pbrl.cli import main as pbrl
from pbrl.preferences.scenarios import load_scenarios
from pbrl.serve.evaluation import SimulatedJudge
from tests.serve.conftest import _free_port, chromium_page, chromium_path, running

CHROMIUM = chromium_path()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="Debian's chromium is not installed (apt-get install -y chromium, or scripts/setup.sh)"
)


@pytest.fixture(scope="module")
def dataset_server(tmp_path_factory, recorded_dataset):
    from pbrl.serve import create_app

    tmp = tmp_path_factory.mktemp("dataset-browser")
    port = _free_port()
    cfg = load_config(
        "serve",
        [
            f"data_dir={tmp / 'data'}",
            f"dataset={recorded_dataset}",
            f"port={port}",
            "labeller=bo",
            "env.resolution=32",
            "env.max_steps=6",
            "compare.group_size=1",
            "compare.num_queries=2",
            "compare.active=false",
            "compare.num_particles=300",
            "evaluate.questions=2",
            "+evaluate.weights.quick=[0.6,0.1,0.1,0.1,0.1]",
        ],
    )
    app = create_app(cfg)
    with running(app, port) as url:
        yield url, tmp / "data", recorded_dataset


@pytest.fixture(scope="module")
def page(dataset_server):
    with chromium_page(dataset_server[0]) as pg:
        yield pg


def test_label_dataset_episodes_in_the_browser(page, dataset_server, tmp_path):
    _, data, dataset = dataset_server
    page.click("#tab-compare")
    assert "episodes.mcap" in page.locator("#cmp-source").text_content()
    page.click("#cmp-start")
    for i, answer in enumerate(["#ans-left", "#ans-right"]):
        page.wait_for_selector("#ans-left:enabled")
        for side in ("left", "right"):  # the recorded camera frames and the path on the house map
            assert page.locator(f"#cmp-{side} img.video").count() == 1
            assert page.locator(f"#cmp-{side} .map img").count() == 1
            assert page.locator(f"#cmp-{side} svg polyline").count() == 1
        page.click(answer)
        page.wait_for_selector(f"#cmp-status[data-answers='{i + 1}']")
    page.wait_for_selector("#cmp-status[data-status='done']")
    page.wait_for_selector("#cmp-estimate table.weights tr >> nth=4")
    rows = page.locator("#cmp-estimate table.weights td.value")
    shown = [float(rows.nth(k).text_content().split("±")[0]) for k in range(5)]
    labels = data / "labels" / "episodes.labels.json"
    rec = json.loads(labels.read_text())
    assert [q["label"] for q in rec["queries"]] == ["first", "second"] and rec["queries"][0]["labeller"] == "bo"
    out = tmp_path / "w.json"
    assert (
        pbrl(
            [
                "infer",
                "method=pairwise",
                f"dataset={dataset}",
                f"labels={labels}",
                f"out={out}",
                "comparisons.num_particles=300",
                "seed=0",
            ]
        )
        == 0
    )
    np.testing.assert_allclose(json.loads(out.read_text())["w"], shown, atol=6e-4)  # the page shows 3 decimals


def test_evaluate_tab_with_the_simulated_judge(page, dataset_server):
    url, data, _ = dataset_server
    sc = {s.key: s for s in load_scenarios("objectnav")}["urgent"]
    judge = SimulatedJudge(sc.expert_weights, sc.objectives)
    page.click("#tab-evaluate")
    page.wait_for_selector("#eval-methods input[value='quick']")
    page.select_option("#eval-scenario", "urgent")
    assert "important meeting" in page.locator("#eval-text").text_content()
    page.uncheck("#eval-methods input[value='scenario_language']")
    # after the labelling test the dataset labels' estimate is offered as "comparisons" too
    methods = page.eval_on_selector_all(".eval-method:checked", "els => els.map(e => e.value)")
    assert {"quick", "uniform"} <= set(methods)
    page.fill("#eval-n", "2")
    page.click("#eval-start")
    with httpx.Client(base_url=url, timeout=60) as c:
        for i in range(2):
            page.wait_for_selector(f"#eval-status[data-answers='{i}'][data-status='waiting']")
            assert page.locator("#eval-options .option").count() == len(methods)
            assert page.locator("#eval-options img.video").count() == len(methods)
            text = page.locator("#eval-options").text_content()
            assert not any(m in text for m in methods)  # method names hidden
            pick = judge.choose(c.get("/api/evaluate/state").json()["question"])
            page.click(f"#eval-options button.pick[data-option='{pick}']")
        page.wait_for_selector("#eval-status[data-status='done']")
        answers = c.get("/api/evaluate/state").json()["answers"]
    wins = {m: sum(a["chosen"] == m for a in answers) for m in methods}
    assert sum(wins.values()) == 2
    for m in methods:
        row = page.locator(f"#eval-table tr[data-scenario='urgent'][data-method='{m}'] td")
        assert [row.nth(k).text_content() for k in (2, 3)] == [str(wins[m]), "2"]
    assert (data / "evaluations" / "answers.csv").read_text().count("\n") == 3
