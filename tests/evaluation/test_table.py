"""The table's formulas against hand computations: ν-prioritised weights, z-normalisation across all
rows, per-column best, the promptability score, Markdown/CSV output; the Pareto front."""

import csv
import io
import json
import math

import pytest
import torch

from pbrl.evaluation.plots import pareto_front, pareto_pairs
from pbrl.evaluation.rollout import EpisodeResult
from pbrl.evaluation.table import (
    TableRow,
    build_table,
    default_nu,
    prioritized_weights,
    promptability,
    row_from_episodes,
    sweep_weights,
    z_normalize,
)

OBJ = ("time_efficiency", "safety")


def _row(method, prio, te, sa, success=0.5):
    return TableRow(
        method,
        prio,
        {"success": success, "spl": 0.4, "distance_to_goal": 1.0, "episode_length": 50.0},
        {"time_efficiency": te, "safety": sa},
        episodes=2,
    )


def hand_table():
    # ours: uniform [1, 4], time-prioritised [3, 2], safety-prioritised [2, 6]  -> 2/2
    # base: time-prioritised [1, 5], safety-prioritised [0, 3]                  -> 1/2 (its safety row is not its best safety)
    return [
        _row("ours", None, 1, 4),
        _row("ours", "time_efficiency", 3, 2, success=0.9),
        _row("ours", "safety", 2, 6),
        _row("base", "time_efficiency", 1, 5),
        _row("base", "safety", 0, 3),
    ]


def test_prioritized_weights_hand():
    cfgs = prioritized_weights(("a", "b", "c", "d", "e"), 4)
    assert cfgs[0] == (None, [0.2] * 5)
    name, w = cfgs[3]
    assert name == "c" and w == pytest.approx([1 / 8, 1 / 8, 4 / 8, 1 / 8, 1 / 8])  # 4 / (4 + 5 - 1)
    assert len(cfgs) == 6 and all(sum(w) == pytest.approx(1.0) for _, w in cfgs)
    assert prioritized_weights(("a", "b", "c"), 3)[1][1] == pytest.approx([0.6, 0.2, 0.2])
    assert default_nu("objectnav") == 4 and default_nu("fleenav") == 3 and default_nu("fleenav", "robothor") == 10


@pytest.mark.parametrize("nu", [0, -2, float("nan")])
def test_nu_must_be_positive(nu):
    with pytest.raises(ValueError, match="nu .* must be a finite number > 0"):
        prioritized_weights(OBJ, nu)


def test_sweep_weights():
    ws = sweep_weights(("a", "b", "c"), "b", [0.2, 0.9])
    assert ws[0] == pytest.approx([0.4, 0.2, 0.4]) and ws[1] == pytest.approx([0.05, 0.9, 0.05])
    with pytest.raises(ValueError, match="unknown objective 'z'"):
        sweep_weights(("a", "b"), "z", [0.5])


def test_z_normalisation_hand():
    rows = hand_table()
    table = build_table(rows, "objectnav", OBJ)
    # time column [1, 3, 2, 1, 0]: mean 7/5, population var (0.16 + 2.56 + 0.36 + 0.16 + 1.96) / 5 = 1.04
    te = torch.tensor([1, 3, 2, 1, 0.0])
    expected = (te - 1.4) / math.sqrt(1.04)
    assert torch.allclose(table.normalized[:, 0], expected.double(), atol=1e-9)
    # safety column [4, 2, 6, 5, 3]: mean 4, var (0 + 4 + 4 + 1 + 1) / 5 = 2
    assert torch.allclose(table.normalized[:, 1], ((torch.tensor([4, 2, 6, 5, 3.0]) - 4) / math.sqrt(2)).double())
    assert table.best["time_efficiency"] == [1] and table.best["safety"] == [2]
    assert table.best["success"] == [1]
    assert table.best["spl"] == [0, 1, 2, 3, 4]  # ties: every row holding the best value
    # a constant column normalises to 0, not NaN
    assert torch.equal(z_normalize(torch.ones(3, 1)), torch.zeros(3, 1, dtype=torch.float64))


def test_promptability_hand():
    rows = hand_table()
    assert promptability(rows, OBJ) == {"ours": (2, 2), "base": (1, 2)}
    # a tie with another row of the same method scores no point (a w-blind policy gets 0/K)
    tied = [_row("s", None, 1, 1), _row("s", "time_efficiency", 1, 1), _row("s", "safety", 1, 1)]
    assert promptability(tied, OBJ) == {"s": (0, 2)}
    # a method with no prioritised rows (EmbCLIP) has no score
    assert "embclip" not in promptability(rows + [_row("embclip", None, 9, 9)], OBJ)
    assert build_table(rows, "objectnav", OBJ).promptability == {"ours": (2, 2), "base": (1, 2)}


def test_markdown_and_csv():
    table = build_table(hand_table(), "objectnav", OBJ, nu=4)
    md = table.to_markdown()
    lines = [ln for ln in md.splitlines() if ln.startswith("| ")]
    assert len(lines) == 1 + 5
    assert "Success ↑" in lines[0] and "Distance to Goal ↓" in lines[0] and "Safety ↑" in lines[0]
    assert "| b | ours | Time Efficiency | **0.900** |" in md  # the best success is bold
    assert "ours 2/2, base 1/2" in md
    parsed = list(csv.DictReader(io.StringIO(table.to_csv())))
    assert [r["prioritized"] for r in parsed] == ["", "time_efficiency", "safety", "time_efficiency", "safety"]
    assert float(parsed[2]["safety"]) == pytest.approx(2 / math.sqrt(2), abs=1e-5)
    assert float(parsed[2]["safety_raw"]) == 6.0
    assert "safety" in parsed[2]["best"].split(";")
    fleenav = build_table(
        [
            TableRow(
                "x",
                None,
                {"success": 1, "plopl": 1, "distance_to_furthest": 2, "episode_length": 3},
                {"time_efficiency": 0, "safety": 0},
            )
        ],
        "fleenav",
        OBJ,
    )
    assert "PLOPL ↑" in fleenav.to_markdown() and "Distance to Furthest ↓" in fleenav.to_markdown()


def test_rows_from_episodes_and_bad_rows():
    eps = [
        EpisodeResult(
            0,
            0,
            [0.5, 0.5],
            {"time_efficiency": -1.0, "safety": 2.0},
            0.0,
            {"success": 1.0, "spl": 0.5, "distance_to_goal": 0.0, "episode_length": 10},
            10,
        ),
        EpisodeResult(
            1,
            0,
            [0.5, 0.5],
            {"time_efficiency": -3.0, "safety": 0.0},
            0.0,
            {"success": 0.0, "spl": 0.0, "distance_to_goal": 2.0, "episode_length": 30},
            30,
        ),
    ]
    row = row_from_episodes("m", None, eps)
    assert row.sub_rewards == {"time_efficiency": -2.0, "safety": 1.0} and row.metrics["episode_length"] == 20
    with pytest.raises(ValueError, match="prioritises unknown objective 'speed'"):
        build_table([_row("m", "speed", 1, 1)], "objectnav", OBJ)
    with pytest.raises(ValueError, match="no episodes"):
        row_from_episodes("m", None, [])


def test_pareto_front_hand():
    pts = torch.tensor([[0.0, 3.0], [1.0, 2.0], [0.5, 1.0], [2.0, 0.0], [1.0, 2.0], [2.0, -1.0]])
    # [0.5, 1] is dominated by [1, 2]; [2, -1] by [2, 0]; the duplicate [1, 2] pair dominate nothing of each other
    assert pareto_front(pts).tolist() == [True, True, False, True, True, False]


def test_unknown_objective_in_pair():
    objs = ("time_efficiency", "house_exploration", "safety")
    with pytest.raises(ValueError, match="unknown objective 'speed' in Pareto pair"):
        pareto_pairs({"pareto": {"pairs": [["time_efficiency", "speed"]]}}, objs)
    with pytest.raises(ValueError, match="two different objectives"):
        pareto_pairs({"pareto": {"pairs": [["safety", "safety"]]}}, objs)
    assert pareto_pairs({"pareto": {"pairs": "auto"}}, objs) == [("time_efficiency", "house_exploration")]


def test_sweep_effect_size_is_cohens_d_between_the_sweep_ends():
    from pbrl.evaluation.plots import sweep_effect_size

    # low: mean 1, population var 1; high: mean 3, var 1 → d = 2 / 1
    d = sweep_effect_size({"house": ([0.0, 2.0], [2.0, 4.0]), "flat": ([1.0, 1.0], [1.0, 1.0])})
    assert d["house"] == pytest.approx(2.0)
    assert d["flat"] == 0.0
    # a response of a hundredth of the episode spread is d = 0.01, whatever Spearman says
    low = [0.0, 10.0, 0.0, 10.0]
    assert sweep_effect_size({"time": (low, [x + 0.05 for x in low])})["time"] == pytest.approx(0.01)


def test_sweep_slope_is_each_episodes_fit_averaged_by_hand():
    """Three points w = 0, 0.5, 1 and three episodes: returns rising 0 -> 1 (slope 1), flat (0) and
    1 -> 3 (2): mean 1, sample std 1, se 1/sqrt(3). One outlier at one point moves the fit by its share
    (its deviation times (w_p - mean w) / sum of squares), where it can swap two of Spearman's means."""
    from pbrl.evaluation.plots import sweep_slope

    returns = [[0.0, 5.0, 1.0], [0.5, 5.0, 2.0], [1.0, 5.0, 3.0]]  # [point][episode]
    s = sweep_slope([0.0, 0.5, 1.0], returns)
    assert s["value"] == pytest.approx(1.0) and s["se"] == pytest.approx(1 / 3**0.5)
    returns[1][1] = 20.0  # the middle point is the mean w: no change of any slope
    assert sweep_slope([0.0, 0.5, 1.0], returns)["value"] == pytest.approx(1.0)
    returns[2][1] = 8.0  # +3 at w = 1: that episode's slope 3 * 0.5 / 0.5 = 3, the mean +1
    assert sweep_slope([0.0, 0.5, 1.0], returns)["value"] == pytest.approx(2.0)
    with pytest.raises(ValueError, match="returns must be"):
        sweep_slope([0.0, 1.0], returns)


def test_changed_episodes_counts_the_episodes_a_prompt_changed():
    """Against the reference row's same episode: a different length or any summed sub-reward off by
    more than the tolerance counts; equal episodes do not; rows of different lengths are an error."""
    from types import SimpleNamespace as E

    from pbrl.evaluation.table import changed_episodes

    ref = [E(steps=10, sub_rewards={"a": 1.0, "b": 0.5}), E(steps=7, sub_rewards={"a": 0.2, "b": 0.0})]
    same = [E(steps=10, sub_rewards={"a": 1.0, "b": 0.5 + 1e-9}), E(steps=7, sub_rewards={"a": 0.2, "b": 0.0})]
    assert changed_episodes(ref, same) == 0
    other = [E(steps=11, sub_rewards={"a": 1.0, "b": 0.5}), E(steps=7, sub_rewards={"a": 0.2, "b": 0.001})]
    assert changed_episodes(ref, other) == 2
    assert changed_episodes(ref, [ref[0], other[1]]) == 1
    with pytest.raises(ValueError, match="1 episodes against 2 of the reference row"):
        changed_episodes(ref, ref[:1])


def test_promptability_margins_by_hand():
    """The row prioritising a leads the best other row in a (uniform: mean 2.0, above b's 1.0) by the
    paired differences 1, 3, 2 -> mean 2, sample std 1, se 1/sqrt(3); b's row trails the uniform row in
    b by -1, -1, -1 (se 0). The uniform row gets no margin; rows of different lengths are an error."""
    from types import SimpleNamespace as E

    from pbrl.evaluation.table import TableRow, build_table, promptability_margins

    ep = lambda a, b: E(sub_rewards={"a": a, "b": b}, metrics={"success": 1.0})  # noqa: E731
    uniform = [ep(1, 2), ep(2, 3), ep(3, 4)]
    row_a = [ep(2, 0), ep(5, 0), ep(5, 0)]
    row_b = [ep(1, 1), ep(1, 2), ep(1, 3)]
    m = promptability_margins([(None, uniform), ("a", row_a), ("b", row_b)])
    assert set(m) == {"a", "b"}
    assert m["a"]["value"] == pytest.approx(2.0) and m["a"]["se"] == pytest.approx(1 / 3**0.5)
    assert m["a"]["rival"] is None
    assert m["b"] == {"value": pytest.approx(-1.0), "se": pytest.approx(0.0), "rival": None}
    with pytest.raises(ValueError, match="same episodes"):
        promptability_margins([(None, uniform), ("a", row_a[:2])])
    # the table prints them
    rows = [
        TableRow(
            "M",
            p,
            {"success": 1.0, "spl": 1.0, "distance_to_goal": 0.0, "episode_length": 5.0},
            {k: sum(x.sub_rewards[k] for x in e) / 3 for k in "ab"},
            3,
        )
        for p, e in [(None, uniform), ("a", row_a), ("b", row_b)]
    ]
    for r in rows:
        r.margin = m.get(r.prioritized)
    text = build_table(rows, "objectnav", ("a", "b")).to_markdown()
    assert "a +2.000 ± 0.577 (vs uniform), b -1.000 ± 0.000 (vs uniform)" in text


def test_margin_gaps_by_hand():
    """A replay of the table above where a's second episode leads by 1 less (its margins 1, 2, 2 against
    the reference's 1, 3, 2: gaps 0, -1, 0, mean -1/3, sample std 1/sqrt(3), se 1/3) and b is unchanged
    (gap 0, se 0). The rival is the reference's (uniform for both), also where the replay's would differ."""
    from types import SimpleNamespace as E

    from pbrl.evaluation.table import margin_gaps

    ep = lambda a, b: E(sub_rewards={"a": a, "b": b})  # noqa: E731
    uniform = [ep(1, 2), ep(2, 3), ep(3, 4)]
    row_a, row_b = [ep(2, 0), ep(5, 0), ep(5, 0)], [ep(1, 1), ep(1, 2), ep(1, 3)]
    replay_a = [ep(2, 0), ep(4, 0), ep(5, 0)]
    ref = [(None, uniform), ("a", row_a), ("b", row_b)]
    g = margin_gaps(ref, [(None, uniform), ("a", replay_a), ("b", row_b)])
    assert set(g) == {"a", "b"}
    assert g["a"]["reference"] == pytest.approx(2.0) and g["a"]["other"] == pytest.approx(5 / 3)
    assert g["a"]["gap"] == pytest.approx(-1 / 3) and g["a"]["se"] == pytest.approx(1 / 3)
    assert g["b"] == {"reference": -1.0, "other": -1.0, "gap": 0.0, "se": 0.0, "rival": None}
    with pytest.raises(ValueError, match="the a row must have the same 3 episodes"):
        margin_gaps(ref, [(None, uniform), ("a", replay_a[:2]), ("b", row_b)])


def test_sweep_runs_each_weight_vector_once(tmp_path):
    """With K = 5 and sweep values starting at 0.2 = 1/K, every objective's first point is the uniform
    w: the sweep runs it once (the same w on the same seeds gives the same episodes) and reuses it, so
    5 x 6 points cost 26 runs; the figures are those of running every point."""
    from types import SimpleNamespace

    from pbrl.evaluation.plots import run_sweep

    objectives = ("a", "b", "c", "d", "e")
    calls = []

    def run(w, n, seed=0, progress=None):
        calls.append(tuple(w))
        if progress is not None:
            progress.update(n)
        return [SimpleNamespace(sub_rewards={o: w[i] * (1 + e) for i, o in enumerate(objectives)}) for e in range(n)]

    def run_many(weights, n, seed=0, progress=None):
        return [run(w, n, seed, progress) for w in weights]

    method = SimpleNamespace(name="M", runner=SimpleNamespace(run_many=run_many))
    c = {"seed": 0, "episodes": 3, "sweep": {"objectives": "all", "low": 0.2, "high": 0.9, "points": 6, "episodes": 3}}
    run_sweep(method, objectives, c, tmp_path)
    assert len(calls) == 26 and len(set(calls)) == 26
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert data["spearman"] == {o: pytest.approx(1.0) for o in objectives}
    assert data["sub_rewards"]["e"][0] == pytest.approx([0.4] * 5)  # the shared uniform point: 0.2 x mean(1, 2, 3)
