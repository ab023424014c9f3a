"""Request-level tests of ``pbrl serve`` (httpx against the running server): bad input gets a clear
message and loses nothing; paths stay inside the data folder; sessions round-trip."""

import json
import os

import numpy as np
import pytest

from pbrl.serve.data_folder import DataFolder, UnsafePathError
from tests.serve.conftest import wait_compare


def _answered_session(client, n_answers=1, **start):
    v = client.post("/api/compare/start", json={"group_size": 1, "num_queries": 2, "active": False, **start}).json()
    assert v["status"] in ("generating", "waiting")
    for i in range(n_answers):
        v = wait_compare(client)
        assert v["status"] == "waiting", v
        r = client.post("/api/compare/answer", json={"query": i, "choice": "left"})
        assert r.status_code == 200, r.text
    return r.json()


def test_empty_instruction_is_refused_with_a_message(client):
    for text in ("", "   \n"):
        r = client.post("/api/instruct", json={"instruction": text})
        assert r.status_code == 422
        assert "instruction is empty" in r.json()["detail"]
    r = client.post("/api/instruct", json={"instruction": "hi", "extra": 1})
    assert r.status_code == 422 and "extra" in r.json()["detail"]


def test_answer_submitted_twice_keeps_the_first(client):
    v = _answered_session(client, 1)
    assert v["answers"] == ["left"] and v["estimate"] is not None
    r = client.post("/api/compare/answer", json={"query": 0, "choice": "right"})
    assert r.status_code == 409
    assert "already answered" in r.json()["detail"] and "kept" in r.json()["detail"]
    after = client.get("/api/compare/state").json()
    assert after["answers"] == ["left"]
    assert after["estimate"]["weights"] == v["estimate"]["weights"]
    # an answer for a query that is not on the page, and a choice that does not exist
    assert client.post("/api/compare/answer", json={"query": 7, "choice": "left"}).status_code == 409
    r = client.post("/api/compare/answer", json={"query": 1, "choice": "up"})
    assert r.status_code == 422 and "choice" in r.json()["detail"]
    assert client.get("/api/compare/state").json()["answers"] == ["left"]


def test_every_answer_is_autosaved(client, server):
    _answered_session(client, 1)
    rec = json.loads((server[1] / "sessions" / "autosave" / "labels.json").read_text())
    assert [c["label"] for c in rec["comparisons"]] == ["left"]
    assert rec["task"] == "objectnav" and len(rec["objectives"]) == 5


def test_active_queries_stop_early_when_confident(client):
    # the test server's stop_std is 1.0: any posterior is "confident" after one label
    v = _answered_session(client, 1, num_queries=5, active=True)
    assert v["status"] == "done" and v["num_answers"] == 1 < v["num_queries"]
    assert "confident" in v["stop_reason"]
    r = client.post("/api/compare/answer", json={"query": 1, "choice": "left"})
    assert r.status_code == 409 and "finished" in r.json()["detail"]


def test_session_from_another_task_is_refused_and_nothing_changes(client, server):
    before = _answered_session(client, 1)
    other = {
        "format": "pbrl-serve-session",
        "version": 1,
        "task": "fleenav",
        "objectives": ["time_efficiency", "house_exploration", "safety"],
        "group_size": 1,
        "comparisons": [{"label": "left", "sub_rewards_first": [[0, 0, 0]], "sub_rewards_second": [[1, 1, 1]]}],
        "instructions": [],
        "demonstrations": [],
    }
    (server[1] / "foreign.json").write_text(json.dumps(other))
    r = client.post("/api/load/session", json={"path": "foreign.json"})
    assert r.status_code == 400
    assert "task 'fleenav'" in r.json()["detail"] and "Nothing was loaded" in r.json()["detail"]
    (server[1] / "notjson.json").write_text("{nope")
    r = client.post("/api/load/session", json={"path": "notjson.json"})
    assert r.status_code == 400 and "not a JSON file" in r.json()["detail"]
    after = client.get("/api/compare/state").json()
    assert after["answers"] == before["answers"] and after["estimate"] == before["estimate"]


def test_paths_outside_the_data_folder_are_refused(client, server, tmp_path):
    outside = tmp_path / "secret.json"
    outside.write_text("{}")
    (server[1] / "link.json").symlink_to(outside)
    for path, why in (
        ("../secret.json", "'..'"),
        (str(outside), "absolute"),
        ("link.json", "outside the data folder"),
        ("a/../../b.json", "'..'"),
        (".hidden", "plain file name"),
    ):
        r = client.post("/api/load/session", json={"path": path})
        assert r.status_code == 400, (path, r.text)
        assert why in r.json()["detail"], (path, r.json())
    assert client.get("/data/..%2F..%2Fetc%2Fpasswd").status_code == 400
    assert client.get("/data/link.json").status_code == 400
    r = client.post("/api/save/session", json={"name": "../escape"})
    assert r.status_code == 422 and "name" in r.json()["detail"]


def test_data_folder_resolution(tmp_path):
    f = DataFolder(tmp_path / "d")
    assert f.resolve("sessions/a/labels.json") == (tmp_path / "d" / "sessions" / "a" / "labels.json").resolve()
    for bad in ("", "/etc/passwd", "..", "a/../..", "C:/x", "a\\b", ".git/config"):
        with pytest.raises(UnsafePathError):
            f.resolve(bad)
    os.symlink(tmp_path, tmp_path / "d" / "up")
    with pytest.raises(UnsafePathError, match="symlink"):
        f.resolve("up/x.json")


def test_session_save_and_reload_round_trip(client, server):
    saved = _answered_session(client, 2)
    assert saved["status"] == "done" and saved["answers"] == ["left", "left"]
    r = client.post("/api/save/session", json={"name": "roundtrip"})
    assert r.status_code == 200, r.text
    files = r.json()["files"]
    assert (server[1] / files["labels"]).is_file() and (server[1] / files["trajectories"]).is_file()
    # the MCAP file holds the 2 × 2M answered trajectories with the sub-rewards the labels were given on
    from pbrl.data.mcap_reader import EpisodeDataset

    sums = [
        ep["next", "sub_rewards"].sum(0).double().numpy()
        for ep in EpisodeDataset(server[1] / files["trajectories"], task="objectnav", decode_images=False)
    ]
    rec = json.loads((server[1] / files["labels"]).read_text())
    expected = [np.asarray(c[k][0]) for c in rec["comparisons"] for k in ("sub_rewards_first", "sub_rewards_second")]
    np.testing.assert_allclose(np.stack(sums), np.stack(expected), atol=1e-5)
    assert client.post("/api/save/session", json={"name": "roundtrip"}).status_code == 409  # no overwrite
    client.post("/api/compare/start", json={"group_size": 1, "num_queries": 2, "active": False})
    wait_compare(client)
    r = client.post("/api/load/session", json={"path": files["labels"]})
    assert r.status_code == 200, r.text
    loaded = r.json()["compare"]
    assert loaded["answers"] == ["left", "left"] and loaded["status"] == "done"
    np.testing.assert_allclose(loaded["estimate"]["weights"], saved["estimate"]["weights"], atol=1e-9)
