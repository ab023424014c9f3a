"""``pbrl serve dataset=<episodes.mcap>``: the Compare tab labels a recorded dataset's episodes; the
autosaved labels file is what ``pbrl infer dataset=… labels=…`` reads, and gives the same estimate."""

import json

import numpy as np
from fastapi.testclient import TestClient

from pbrl.cli import command_line, load_config
from pbrl.cli import main as pbrl
from pbrl.preferences.labels_file import read_labels_file
from pbrl.serve import create_app
from tests.serve.conftest import wait_state

LEARNER = ["compare.num_particles=400", "compare.seed=3", "compare.alpha=0.6666666666666666"]
INFER_LEARNER = ["comparisons.num_particles=400", "seed=3", "user.alpha=0.6666666666666666"]


def _app(tmp_path, dataset, *extra):
    cfg = load_config(
        "serve",
        [
            f"data_dir={tmp_path / 'data'}",
            f"dataset={dataset}",
            "env.resolution=32",
            "env.max_steps=8",
            *LEARNER,
            *extra,
        ],
    )
    return create_app(cfg)


def _settle(c, timeout=60):
    return wait_state(c, "/api/compare/state", timeout=timeout, poll=0.05)


def _label(c, choices, **start):
    v = c.post("/api/compare/start", json=start).json()
    shown = []
    for i, choice in enumerate(choices):
        v = _settle(c)
        assert v["status"] == "waiting", v
        q = v["query"]
        shown.append(([t["episode"] for t in q["left"]], [t["episode"] for t in q["right"]]))
        for t in q["left"] + q["right"]:  # what the page draws: camera GIF, path, map of its house
            assert c.get(t["gif"]).content[:4] == b"GIF8"
            assert len(t["path"]) == t["steps"] + 1 and t["map"]["url"].endswith(".png")
        r = c.post("/api/compare/answer", json={"query": i, "choice": choice})
        assert r.status_code == 200, r.text
        v = r.json()
    return _settle(c), shown


def test_label_in_the_app_then_infer_from_the_file(tmp_path, recorded_dataset, capsys):
    app = _app(tmp_path, recorded_dataset, "labeller=ana")
    labels = tmp_path / "data" / "labels" / "episodes.labels.json"
    with TestClient(app, base_url="http://127.0.0.1") as c:
        status = c.get("/api/status").json()
        st = status["dataset"]
        assert st["episodes"] == 6 and st["labels_file"] == str(labels) and st["warnings"] == []
        assert "labels do not depend on a policy" in status["warning"]  # no checkpoint: only the rollouts are random
        v, shown = _label(c, ["left", "right", "cant_tell"], group_size=2, num_queries=3, active=False)
        assert v["status"] == "done" and v["answers"] == ["left", "right", "cant_tell"]
        app_w = np.array(v["estimate"]["weights"])
    app.state.pbrl.runner.close()
    f = read_labels_file(labels)  # autosaved, in the documented format, with the fingerprint
    assert [q.label for q in f.queries] == [1, 0, -1] and {q.labeller for q in f.queries} == {"ana"}
    assert [(list(q.first), list(q.second)) for q in f.queries] == [
        ([e.rpartition(":")[2] for e in a], [e.rpartition(":")[2] for e in b]) for a, b in shown
    ]
    assert json.loads(labels.read_text())["dataset"]["fingerprint"].startswith("sha256:")
    out = tmp_path / "w.json"
    capsys.readouterr()
    assert (
        pbrl(["infer", "method=group", f"dataset={recorded_dataset}", f"labels={labels}", f"out={out}", *INFER_LEARNER])
        == 0
    )
    inferred = json.loads(out.read_text())
    assert inferred["metadata"]["labels"]["queries"] == 3 and inferred["metadata"]["labels"]["group_size"] == 2
    np.testing.assert_allclose(inferred["w"], app_w, atol=1e-12)


def test_pairwise_labels_continue_an_existing_file(tmp_path, recorded_dataset):
    """M = 1 gives pairwise labels; a second server on the same file keeps its queries and asks new ones."""
    app = _app(tmp_path, recorded_dataset)
    with TestClient(app, base_url="http://127.0.0.1") as c:
        _label(c, ["left", "right"], group_size=1, num_queries=2, active=False)
    app.state.pbrl.runner.close()
    labels = tmp_path / "data" / "labels" / "episodes.labels.json"
    before = read_labels_file(labels).queries
    app = _app(tmp_path, recorded_dataset, "compare.num_queries=4", "compare.active=true")
    with TestClient(app, base_url="http://127.0.0.1") as c:
        assert c.get("/api/status").json()["dataset"]["group_size"] == 1
        r = c.post("/api/compare/start", json={"group_size": 2})
        assert r.status_code == 400 and "M=1" in r.json()["detail"]  # one labels file holds one M
        c.post("/api/compare/start", json={"group_size": 1, "num_queries": 4, "active": True})
        v = _settle(c)
        assert v["num_answers"] == 2 and v["estimate"] is not None  # the file's answers count and are fitted
        more = []
        for i in (2, 3):
            v = _settle(c)
            q = v["query"]
            more.append((q["left"][0]["episode"], q["right"][0]["episode"]))
            assert q["information"] is not None  # chosen by expected information
            c.post("/api/compare/answer", json={"query": i, "choice": "left"})
        v = _settle(c)
        assert v["status"] == "done"
    app.state.pbrl.runner.close()
    after = read_labels_file(labels).queries
    assert after[:2] == before and len(after) == 4  # nothing earlier lost
    asked = [frozenset((q.first, q.second)) for q in after]
    assert len(set(asked)) == 4  # no query asked twice
    out = tmp_path / "w.json"
    assert (
        pbrl(
            [
                "infer",
                "method=pairwise",
                f"dataset={recorded_dataset}",
                f"labels={labels}",
                f"out={out}",
                *INFER_LEARNER,
            ]
        )
        == 0
    )
    np.testing.assert_allclose(json.loads(out.read_text())["w"], v["estimate"]["weights"], atol=1e-12)


def _serve_error(capsys, *args) -> str:
    capsys.readouterr()
    assert command_line(["serve", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pbrl serve: ") and "\n" not in err and "Traceback" not in err
    return err


def test_bad_dataset_input_is_one_line_before_any_work(tmp_path, recorded_dataset, capsys):
    data = f"data_dir={tmp_path / 'data'}"
    assert "no such file" in _serve_error(capsys, data, f"dataset={tmp_path / 'missing.mcap'}")
    assert "labels= is the labels file of dataset=" in _serve_error(capsys, data, f"labels={tmp_path / 'l.json'}")
    # a labels file of another dataset (its fingerprint does not match these episodes): refused, untouched
    other = tmp_path / "other.json"
    other.write_text(
        json.dumps(
            {
                "format": "pbrl-labels",
                "version": 1,
                "task": "objectnav",
                "objectives": [
                    "time_efficiency",
                    "path_efficiency",
                    "house_exploration",
                    "object_exploration",
                    "safety",
                ],
                "dataset": {"file": "elsewhere.mcap", "fingerprint": "sha256:" + "0" * 64},
                "queries": [{"first": [0], "second": [1], "label": "first"}],
            }
        )
    )
    before = other.read_bytes()
    err = _serve_error(capsys, data, f"dataset={recorded_dataset}", f"labels={other}")
    assert "made on another dataset (elsewhere.mcap)" in err
    assert other.read_bytes() == before
    # an episode the dataset does not have
    rec = json.loads(before)
    rec.pop("dataset")
    rec["queries"] = [{"first": [0], "second": [17], "label": "first"}]
    missing = tmp_path / "missing-episode.json"
    missing.write_text(json.dumps(rec))
    assert "episode 17 is not in dataset episodes.mcap" in _serve_error(
        capsys, data, f"dataset={recorded_dataset}", f"labels={missing}"
    )
    fleenav = tmp_path / "fleenav.json"
    fleenav.write_text(json.dumps({**rec, "task": "fleenav"}))
    assert "task 'fleenav'" in _serve_error(capsys, data, f"dataset={recorded_dataset}", f"labels={fleenav}")
    # a checkpoint of another task than the dataset's
    from pbrl.training.checkpoint import save_checkpoint
    from pbrl.training.env_factory import build_actor_critic

    flee = {
        "env": {"task": "fleenav", "obs_mode": "state", "resolution": 32, "house": {"preset": "small"}},
        "model": {"visual_encoder": {"name": "state_mlp"}, "recurrent": {"hidden_size": 16}},
    }
    ckpt = save_checkpoint(
        tmp_path / "flee.pt", model=build_actor_critic(flee)[0], optimizer=None, counters={"frames": 1}, config=flee
    )
    err = _serve_error(capsys, data, f"dataset={recorded_dataset}", f"checkpoint={ckpt}")
    assert "records task 'objectnav'" in err and "'fleenav'" in err
    assert not (tmp_path / "data" / "labels").exists()  # nothing written by any of them


def test_truncated_dataset_uses_its_complete_episodes(tmp_path, recorded_dataset):
    cut = tmp_path / "cut.mcap"
    data = recorded_dataset.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.75)])
    app = _app(tmp_path, cut)
    with TestClient(app, base_url="http://127.0.0.1") as c:
        st = c.get("/api/status").json()["dataset"]
        assert 2 <= st["episodes"] < 6
        assert len(st["warnings"]) == 1 and str(cut) in st["warnings"][0] and "truncated" in st["warnings"][0]
        _, shown = _label(c, ["left"], group_size=1, num_queries=1, active=False)
        complete = {f"cut.mcap:{i}" for i in range(st["episodes"])}
        assert set(shown[0][0] + shown[0][1]) <= complete
    # a recorded house that cannot be regenerated (not a procedural preset): no image, the path on a blank map
    state = app.state.pbrl
    assert state.house_map_of({"preset": "robothor-ai2thor", "seed": 2, "width": 4.0, "depth": 3.0}) == {
        "url": None,
        "extent": [-0.2, 4.2, -0.2, 3.2],
    }
    assert state.house_map_of(None) == {"url": None, "extent": None}
    app.state.pbrl.runner.close()


def test_record_writes_camera_frames_for_a_state_policy(tmp_path):
    """``pbrl record`` of a checkpoint that observes only ``state`` renders in SAPIEN: the file has the
    camera frames the labelling page shows."""
    from pbrl.data import EpisodeDataset
    from pbrl.training.checkpoint import save_checkpoint
    from pbrl.training.env_factory import build_actor_critic

    env = {
        "task": "objectnav",
        "obs_mode": "state",
        "resolution": 32,
        "max_steps": 6,
        "house": {"preset": "small", "seeds": [0]},
        "seed": 0,
    }
    model = {"visual_encoder": {"name": "state_mlp"}, "recurrent": {"hidden_size": 16}}
    ac, _ = build_actor_critic({"env": env, "model": model})
    ckpt = save_checkpoint(
        tmp_path / "state.pt", model=ac, optimizer=None, counters={"frames": 8}, config={"env": env, "model": model}
    )
    out = tmp_path / "state.mcap"
    assert (
        pbrl(["record", f"checkpoint={ckpt}", "episodes=1", f"out={out}", "env.house.preset=small", "env.max_steps=6"])
        == 0
    )
    (ep,) = EpisodeDataset(out)
    assert ep["rgb"].shape == (len(ep), 32, 32, 3) and ep["rgb"].float().std() > 0
