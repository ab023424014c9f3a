"""The Evaluate tab (paper Table 4): blinded questions, a simulated judge answering them over HTTP,
win rates against a hand count, answers kept across runs and servers, bad answer files refused."""

import csv
import json

import pytest
from fastapi.testclient import TestClient

from pbrl.cli import command_line, load_config
from pbrl.preferences.scenarios import load_scenarios
from pbrl.serve import create_app
from pbrl.serve.evaluation import ANSWER_COLUMNS, AnswersBoard, EvaluationFileError, SimulatedJudge, win_rates
from tests.serve.conftest import wait_state

QUICK = "[0.6,0.1,0.1,0.1,0.1]"
SAFE = "[0.05,0.05,0.05,0.05,0.8]"


def _app(data_dir, *extra):
    cfg = load_config(
        "serve",
        [
            f"data_dir={data_dir}",
            "env.resolution=32",
            "env.max_steps=6",
            f"+evaluate.weights.quick={QUICK}",
            f"+evaluate.weights.safe={SAFE}",
            *extra,
        ],
    )
    return create_app(cfg)


def _settle(c, timeout=120):
    return wait_state(c, "/api/evaluate/state", timeout=timeout, poll=0.05)


def hand_count(answers) -> dict:
    """(scenario, method) -> [wins, questions], counted here from the revealed answers."""
    out = {}
    for a in answers:
        for m in a["shown"].split(";"):
            c = out.setdefault(m, [0, 0])
            c[0] += int(m == a["chosen"])
            c[1] += 1
    return out


def run_judged(c, scenario, methods, questions):
    """Start an evaluation and let the simulated judge answer every question; the revealed answers."""
    sc = {s.key: s for s in load_scenarios("objectnav")}[scenario]
    judge = SimulatedJudge(sc.expert_weights, sc.objectives)
    c.post("/api/evaluate/start", json={"scenario": scenario, "methods": methods, "questions": questions})
    picks = []
    for i in range(questions):
        v = _settle(c)
        assert v["status"] == "waiting", v
        q = v["question"]
        text = json.dumps(q)
        assert not any(f'"{m}"' in text for m in methods) and "weights" not in text  # blinded
        assert [o["label"] for o in q["options"]] == ["A", "B", "C"][: len(methods)]
        picks.append((judge.choose(q), judge.scores(q["options"])))
        r = c.post("/api/evaluate/answer", json={"question": i, "option": picks[-1][0]})
        assert r.status_code == 200, r.text
    v = _settle(c)
    assert v["status"] == "done"
    for (pick, scores), a in zip(picks, v["answers"]):
        assert a["position"] == pick and a["shown"].split(";")[pick] == a["chosen"]
        assert scores[pick] == max(scores)  # the judge's rule: best w*·r(τ)
    return v


def test_simulated_judge_runs_the_flow_and_win_rates_match_a_hand_count(tmp_path):
    app = _app(tmp_path / "data")
    methods = ["uniform", "quick", "safe"]
    with TestClient(app, base_url="http://127.0.0.1") as c:
        setup = c.get("/api/evaluate/setup").json()
        assert {"uniform", "quick", "safe", "scenario_language"} <= {m["name"] for m in setup["methods"]}
        assert "urgent" in [s["key"] for s in setup["scenarios"]]
        v = run_judged(c, "urgent", methods, 3)
        orders = [a["shown"] for a in v["answers"]]
        assert all(sorted(o.split(";")) == sorted(methods) for o in orders) and len(set(orders)) > 1  # shuffled
        counts = hand_count(v["answers"])
        table = {(r["scenario"], r["method"]): r for r in v["win_rates"]}
        for m, (wins, n) in counts.items():
            for scenario in ("urgent", "(all)"):
                assert (table[scenario, m]["wins"], table[scenario, m]["questions"]) == (wins, n)
                assert table[scenario, m]["win_rate"] == round(wins / n, 4)
        assert sum(w for w, _ in counts.values()) == 3
        r = c.post("/api/evaluate/answer", json={"question": 2, "option": 0})
        assert r.status_code == 409  # answered once, kept
        # the CSV files say the same
        with open(tmp_path / "data" / "evaluations" / "win_rates.csv", newline="") as f:
            rows = {(r["scenario"], r["method"]): r for r in csv.DictReader(f)}
        assert {k: (int(r["wins"]), int(r["questions"])) for k, r in rows.items() if k[0] == "urgent"} == {
            ("urgent", m): tuple(x) for m, x in counts.items()
        }
        # a second scenario in the same server: earlier answers stay, pooled rows add up
        v2 = run_judged(c, "quiet_operation", ["uniform", "safe"], 2)
        table = {(r["scenario"], r["method"]): r for r in v2["win_rates"]}
        assert table["(all)", "uniform"]["questions"] == 5 and table["(all)", "quick"]["questions"] == 3
        assert table["quiet_operation", "safe"]["questions"] == 2
    app.state.pbrl.runner.close()
    # a new server on the same folder continues the same answers file
    app = _app(tmp_path / "data")
    with TestClient(app, base_url="http://127.0.0.1") as c:
        assert len(c.get("/api/evaluate/state").json()["win_rates"]) == len(v2["win_rates"])
        run_judged(c, "urgent", ["quick", "safe"], 1)
    app.state.pbrl.runner.close()
    with open(tmp_path / "data" / "evaluations" / "answers.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["scenario"] for r in rows] == ["urgent"] * 3 + ["quiet_operation"] * 2 + ["urgent"]
    assert json.loads(rows[0]["weights"])["quick"] == [0.6, 0.1, 0.1, 0.1, 0.1]


def test_bad_evaluation_requests(tmp_path):
    app = _app(tmp_path / "data")
    with TestClient(app, base_url="http://127.0.0.1") as c:
        r = c.post("/api/evaluate/start", json={"scenario": "nowhere", "methods": ["uniform", "quick"]})
        assert r.status_code == 400 and "unknown scenario" in r.json()["detail"]
        r = c.post("/api/evaluate/start", json={"scenario": "urgent", "methods": ["uniform", "comparisons"]})
        assert r.status_code == 400 and "no weights yet" in r.json()["detail"]
        r = c.post("/api/evaluate/start", json={"scenario": "urgent", "methods": ["uniform"]})
        assert r.status_code == 422
        r = c.post("/api/evaluate/answer", json={"question": 0, "option": 0})
        assert r.status_code == 409 and "Start" in r.json()["detail"]
        c.post("/api/evaluate/start", json={"scenario": "urgent", "methods": ["uniform", "quick"], "questions": 1})
        _settle(c)
        r = c.post("/api/evaluate/answer", json={"question": 0, "option": 5})
        assert r.status_code == 409 and "does not exist" in r.json()["detail"]
        assert not (tmp_path / "data" / "evaluations" / "answers.csv").exists()
    app.state.pbrl.runner.close()


def test_win_rates_by_hand():
    rows = [
        {"scenario": "a", "shown": "x;y;z", "chosen": "x"},
        {"scenario": "a", "shown": "z;x;y", "chosen": "x"},
        {"scenario": "a", "shown": "y;x;z", "chosen": "z"},
        {"scenario": "b", "shown": "x;y", "chosen": "y"},
    ]
    got = {(r["scenario"], r["method"]): (r["wins"], r["questions"], r["win_rate"]) for r in win_rates(rows)}
    assert got == {
        ("a", "x"): (2, 3, 0.6667),
        ("a", "y"): (0, 3, 0.0),
        ("a", "z"): (1, 3, 0.3333),
        ("b", "x"): (0, 1, 0.0),
        ("b", "y"): (1, 1, 1.0),
        ("(all)", "x"): (2, 4, 0.5),
        ("(all)", "y"): (1, 4, 0.25),
        ("(all)", "z"): (1, 3, 0.3333),
    }


def test_a_foreign_answers_file_is_refused_and_kept(tmp_path, capsys):
    folder = tmp_path / "data" / "evaluations"
    folder.mkdir(parents=True)
    (folder / "answers.csv").write_text("name,score\nana,3\n")
    before = (folder / "answers.csv").read_bytes()
    with pytest.raises(EvaluationFileError, match="not a pbrl evaluation answers file"):
        AnswersBoard(folder)
    capsys.readouterr()
    assert command_line(["serve", f"data_dir={tmp_path / 'data'}"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("pbrl serve: ") and "answers.csv is not a pbrl evaluation answers file" in err
    assert "\n" not in err and (folder / "answers.csv").read_bytes() == before
    # a row whose chosen method was not shown is damage too
    (folder / "answers.csv").write_text(",".join(ANSWER_COLUMNS) + "\n" + "t,,urgent,0,200,a;b,c,0,,{}\n")
    with pytest.raises(EvaluationFileError, match="line 2 is malformed"):
        AnswersBoard(folder)


def test_weights_from_a_file_and_bad_weights(tmp_path, capsys):
    f = tmp_path / "methods.json"
    f.write_text(json.dumps({"expert": {"safety": 1.0}, "fast": [1, 0, 0, 0, 0]}))
    app = _app(tmp_path / "data", f"evaluate.weights_file={f}")
    names = {
        m["name"] for m in TestClient(app, base_url="http://127.0.0.1").get("/api/evaluate/setup").json()["methods"]
    }
    assert {"expert", "fast", "quick", "safe"} <= names
    app.state.pbrl.runner.close()
    f.write_text(json.dumps({"bad": [0.5, 0.5, 0.5, 0, 0]}))
    with pytest.raises(ValueError, match="must sum to 1"):
        _app(tmp_path / "data", f"evaluate.weights_file={f}")
    f.write_text(json.dumps({"uniform": [0.2] * 5}))
    with pytest.raises(ValueError, match="built-in method"):
        _app(tmp_path / "data", f"evaluate.weights_file={f}")
