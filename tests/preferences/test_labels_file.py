"""Offline inference: ``pbrl infer method=pairwise|group dataset=<episodes.mcap> labels=<file>``.

A dataset written by ``pbrl record`` (a random policy, a few short episodes), a labels file of
people's answers on its episodes, the estimate it gives (the same as the learner on the same
comparisons in memory), several labellers, and each kind of bad input refused with one line.
"""

import json
import warnings

import numpy as np
import pytest

from pbrl.cli import main
from pbrl.preferences.comparisons import SKIP, GroupComparisons, PairwiseComparisons
from pbrl.preferences.group import GroupComparisonLearner
from pbrl.preferences.labels_file import DatasetEpisodes, LabelsFileError, read_labels_file, write_labels_file
from pbrl.preferences.pairwise import PairwiseLearner
from pbrl.preferences.simulated_users import SimulatedUser

OBJECTNAV = ("time_efficiency", "path_efficiency", "house_exploration", "object_exploration", "safety")
EPISODES = 6


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """``pbrl record``: 6 episodes of the random policy, small houses, ≤ 6 steps, 16² images."""
    out = tmp_path_factory.mktemp("rec") / "episodes.mcap"
    assert (
        main(
            [
                "record",
                "policy=random",
                f"episodes={EPISODES}",
                "env.house.preset=small",
                "env.resolution=16",
                "env.max_steps=6",
                f"out={out}",
            ]
        )
        == 0
    )
    return out


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """A dataset written by the recorder from synthetic episodes (no env): for the error cases."""
    from pbrl.data import EpisodeRecorder
    from tests.data.episodes import synthetic_episode

    path = tmp_path_factory.mktemp("syn") / "syn.mcap"
    with EpisodeRecorder(path, task="objectnav", objectives=list(OBJECTNAV)) as rec:
        for i in range(6):
            rec.write_episode(synthetic_episode(5, seed=i, resolution=8))
    return path


def _labels(path, queries, *, task="objectnav", objectives=OBJECTNAV, **extra):
    path.write_text(
        json.dumps(
            {
                "format": "pbrl-labels",
                "version": 1,
                "task": task,
                "objectives": list(objectives),
                "queries": queries,
                **extra,
            }
        )
    )
    return path


def _infer(tmp_path, capsys, *args):
    out = tmp_path / "w.json"
    assert main(["infer", f"out={out}", *args]) == 0
    capsys.readouterr()
    return json.loads(out.read_text())


def _refused(tmp_path, capsys, match, *args):
    """The command ends with exit status 2 and ONE line ``pbrl infer: ...`` naming the problem; nothing written."""
    out = tmp_path / "refused.json"
    with pytest.raises(SystemExit) as e:
        main(["infer", f"out={out}", *args])
    assert e.value.code == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip() and not ln.startswith("WARNING ")]
    assert len(err) == 1 and err[0].startswith("pbrl infer: "), err
    assert match in err[0], err[0]
    assert not out.exists()
    return err[0]


def test_round_trip_record_labels_infer(recorded, tmp_path, capsys):
    """record → simulated user labels group queries → labels file → pbrl infer = the learner in memory."""
    ds = DatasetEpisodes.read(recorded)
    assert len(ds.sub_rewards) == EPISODES and ds.task == "objectnav" and ds.objectives == OBJECTNAV
    ids = [int(k.rpartition(":")[2]) for k in ds.sub_rewards]
    r = {i: ds.sub_rewards[f"{recorded.name}:{i}"] for i in ids}
    user = SimulatedUser([0.5, 0.1, 0.1, 0.1, 0.2], seed=0)
    rng = np.random.default_rng(0)
    queries, r1, r2, y = [], [], [], []
    for _ in range(6):
        a, b, c, d = (int(x) for x in rng.choice(ids, 4, replace=False))
        g1, g2 = np.stack([r[a], r[b]]), np.stack([r[c], r[d]])
        label = user.label_groups(g1, g2)
        if {frozenset((a, b)), frozenset((c, d))} in [{frozenset(q["first"]), frozenset(q["second"])} for q in queries]:
            continue
        queries.append({"first": [a, b], "second": [c, d], "label": {1: "first", 0: "second", -1: "skip"}[label]})
        r1.append(g1), r2.append(g2), y.append(label)
    labels = write_labels_file(
        tmp_path / "labels.json", task="objectnav", objectives=OBJECTNAV, queries=queries, dataset=ds
    )
    assert read_labels_file(labels).dataset["fingerprint"].startswith("sha256:")
    saved = _infer(
        tmp_path, capsys, "method=group", f"dataset={recorded}", f"labels={labels}", "comparisons.num_particles=500"
    )
    direct = GroupComparisonLearner(num_particles=500, seed=0).fit(
        GroupComparisons(np.stack(r1), np.stack(r2), np.array(y), None, OBJECTNAV)
    )
    np.testing.assert_allclose(saved["w"], direct.weights, atol=1e-12)
    np.testing.assert_allclose(saved["uncertainty"]["std"], direct.std, atol=1e-12)
    assert saved["metadata"]["estimator"] == "posterior_mean" and saved["metadata"]["group_size"] == 2
    assert (
        saved["metadata"]["labels"]["queries"] == len(queries) and saved["metadata"]["dataset"]["episodes"] == EPISODES
    )
    assert saved["metadata"]["dataset"]["policy"] == "random" and "labellers" not in saved

    # the same labels as a .jsonl file (header line + one query per line) give the same estimate
    jsonl = write_labels_file(
        tmp_path / "labels.jsonl", task="objectnav", objectives=OBJECTNAV, queries=queries, dataset=ds
    )
    assert len(jsonl.read_text().splitlines()) == len(queries) + 1
    again = _infer(
        tmp_path,
        capsys,
        "method=group",
        f"dataset={recorded}",
        f"labels={jsonl}",
        "comparisons.num_particles=500",
        "overwrite=true",
    )
    assert again["w"] == saved["w"]

    # the paper's MLE on request, on the same file
    mle = _infer(
        tmp_path,
        capsys,
        "method=group",
        f"dataset={recorded}",
        f"labels={labels}",
        "comparisons.estimator=mle",
        "overwrite=true",
    )
    if any(v != SKIP for v in y):
        direct_mle = GroupComparisonLearner(estimator="mle", seed=0).fit(
            GroupComparisons(np.stack(r1), np.stack(r2), np.array(y), None, OBJECTNAV)
        )
        np.testing.assert_allclose(mle["w"], direct_mle.weights, atol=1e-9)
        assert mle["uncertainty"] is None and mle["metadata"]["estimator"] == "mle"


def test_pairwise_labels_several_labellers(synthetic, tmp_path, capsys):
    ds = DatasetEpisodes.read(synthetic)
    r = [ds.sub_rewards[f"syn.mcap:{i}"] for i in range(6)]
    queries = [
        {"first": 0, "second": 1, "label": "first", "labeller": "ana", "time": "2026-12-15T07:00:00Z"},
        {"first": [2], "second": [3], "label": "second", "labeller": "ana"},
        {"first": "syn.mcap:4", "second": 5, "label": "skip", "labeller": "ana"},
        {"first": 0, "second": 1, "label": "second", "labeller": "bo"},  # same query, other labeller
        {"first": 3, "second": 4, "label": "first", "labeller": "bo"},
    ]
    labels = _labels(tmp_path / "l.json", queries)
    saved = _infer(
        tmp_path,
        capsys,
        "method=pairwise",
        f"dataset={synthetic}",
        f"labels={labels}",
        "comparisons.num_particles=500",
        "scenario=urgent",
    )
    assert set(saved["labellers"]) == {"ana", "bo"}
    label = {"first": 1, "second": 0, "skip": -1}
    idx = lambda x: int(str(x[0] if isinstance(x, list) else x).rpartition(":")[2])  # noqa: E731

    def direct(qs):
        d = PairwiseComparisons(
            np.stack([r[idx(q["first"])] for q in qs]),
            np.stack([r[idx(q["second"])] for q in qs]),
            np.array([label[q["label"]] for q in qs]),
            OBJECTNAV,
        )
        return PairwiseLearner(num_particles=500, seed=0).fit(d).weights

    np.testing.assert_allclose(saved["w"], direct(queries), atol=1e-12)  # pooled
    np.testing.assert_allclose(saved["labellers"]["ana"]["w"], direct(queries[:3]), atol=1e-12)
    np.testing.assert_allclose(saved["labellers"]["bo"]["w"], direct(queries[3:]), atol=1e-12)
    assert saved["labellers"]["ana"]["num_queries"] == 3 and saved["labellers"]["ana"]["num_labelled"] == 2
    assert saved["metadata"]["scenario"]["key"] == "urgent"


def test_each_bad_labels_file_is_refused_with_one_line(synthetic, tmp_path, capsys):
    ok = {"first": [0], "second": [1], "label": "first"}
    ds = [f"dataset={synthetic}"]
    cases = {
        "episode 9 is not in dataset syn.mcap (6 complete episode(s)": _labels(
            tmp_path / "a.json", [ok, {"first": [2], "second": [9], "label": "second"}]
        ),
        "is for task 'objectnav' but dataset syn.mcap records 'fleenav'": None,  # below: other dataset task
        "has K=3 objectives": _labels(tmp_path / "b.json", [ok], objectives=OBJECTNAV[:3]),
        "query 2 repeats query 0": _labels(
            tmp_path / "c.json",
            [ok, {"first": 2, "second": 3, "label": "skip"}, {"first": [1], "second": [0], "label": "second"}],
        ),
        "query 1: unknown label 'left'; use one of first, second, skip": _labels(
            tmp_path / "d.json", [ok, {"first": 2, "second": 3, "label": "left"}]
        ),
        "has labels format version 2": _labels(tmp_path / "e.json", [ok]),
        "query 0: episode 1 is on both sides": _labels(
            tmp_path / "f.json", [{"first": 1, "second": [1], "label": "skip"}]
        ),
        "is not a pbrl labels file": tmp_path / "g.json",
    }
    raw = json.loads((tmp_path / "e.json").read_text())
    (tmp_path / "e.json").write_text(json.dumps({**raw, "version": 2}))
    (tmp_path / "g.json").write_text(json.dumps({"queries": [ok]}))
    for match, path in cases.items():
        if path is None:
            continue
        _refused(tmp_path, capsys, match, "method=pairwise", *ds, f"labels={path}")
    # task: a FleeNav labels file on an ObjectNav dataset
    flee = _labels(
        tmp_path / "h.json", [ok], task="fleenav", objectives=("time_efficiency", "house_exploration", "safety")
    )
    _refused(
        tmp_path,
        capsys,
        "is for task 'fleenav' but dataset syn.mcap records 'objectnav'",
        "method=pairwise",
        *ds,
        f"labels={flee}",
    )
    # a labels file of another dataset: its fingerprint does not match these episodes' sub-rewards
    made = write_labels_file(
        tmp_path / "i.json",
        task="objectnav",
        objectives=OBJECTNAV,
        queries=[ok],
        dataset=DatasetEpisodes.read(synthetic),
    )
    rec = json.loads(made.read_text())
    rec["dataset"]["fingerprint"] = "sha256:" + "0" * 64
    made.write_text(json.dumps(rec))
    _refused(tmp_path, capsys, "was made on another dataset", "method=pairwise", *ds, f"labels={made}")
    # group queries given to method=pairwise
    grp = _labels(tmp_path / "j.json", [{"first": [0, 1], "second": [2, 3], "label": "first"}])
    _refused(tmp_path, capsys, "use method=group", "method=pairwise", *ds, f"labels={grp}")
    # labels without a dataset
    _refused(tmp_path, capsys, "dataset= and labels= go together", "method=group", f"labels={grp}")


def test_truncated_dataset_uses_its_complete_episodes(synthetic, tmp_path, capsys):
    """A cut-off file: the complete episodes are used, the warning names the file; a label on a lost one is refused."""
    cut = tmp_path / "cut.mcap"
    data = synthetic.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = DatasetEpisodes.read(cut)
    n = len(ds.sub_rewards)
    assert 0 < n < 6 and ds.warnings and str(cut) in ds.warnings[0]
    good = _labels(tmp_path / "ok.json", [{"first": 0, "second": 1, "label": "first"}])
    out = tmp_path / "w.json"
    assert (
        main(
            [
                "infer",
                "method=pairwise",
                f"dataset={cut}",
                f"labels={good}",
                f"out={out}",
                "comparisons.num_particles=300",
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    assert f"WARNING pbrl.preferences.infer: {cut}" in err and "truncated" in err
    assert json.loads(out.read_text())["metadata"]["dataset"]["warnings"]
    lost = _labels(tmp_path / "lost.json", [{"first": 0, "second": 5, "label": "first"}])
    line = _refused(
        tmp_path, capsys, "episode 5 is not in dataset cut.mcap", "method=pairwise", f"dataset={cut}", f"labels={lost}"
    )
    assert "truncated" in line


def test_existing_out_is_not_overwritten(synthetic, tmp_path, capsys):
    labels = _labels(tmp_path / "l.json", [{"first": 0, "second": 1, "label": "first"}])
    out = tmp_path / "refused.json"
    out.write_text("keep me")
    with pytest.raises(SystemExit) as e:
        main(["infer", "method=pairwise", f"dataset={synthetic}", f"labels={labels}", f"out={out}"])
    assert e.value.code == 2
    assert (
        capsys.readouterr().err.strip() == f"pbrl infer: {out} exists; pass overwrite=true to replace it, or "
        "choose another out="
    )
    assert out.read_text() == "keep me"
    assert (
        main(
            [
                "infer",
                "method=pairwise",
                f"dataset={synthetic}",
                f"labels={labels}",
                f"out={out}",
                "overwrite=true",
                "comparisons.num_particles=300",
            ]
        )
        == 0
    )
    assert "w" in json.loads(out.read_text())


def test_write_labels_file_refuses_what_it_could_not_read(tmp_path):
    with pytest.raises(LabelsFileError, match="unknown label 'maybe'"):
        write_labels_file(
            tmp_path / "x.json",
            task="objectnav",
            objectives=OBJECTNAV,
            queries=[{"first": 0, "second": 1, "label": "maybe"}],
        )
    with pytest.raises(LabelsFileError, match="mixes group sizes"):
        write_labels_file(
            tmp_path / "x.json",
            task="objectnav",
            objectives=OBJECTNAV,
            queries=[{"first": 0, "second": 1, "label": "skip"}, {"first": [2, 3], "second": [4, 5], "label": "skip"}],
        )
    with pytest.raises(LabelsFileError, match="is not an ISO 8601"):
        write_labels_file(
            tmp_path / "x.json",
            task="objectnav",
            objectives=OBJECTNAV,
            queries=[{"first": 0, "second": 1, "label": "skip", "time": "yesterday"}],
        )
    assert not (tmp_path / "x.json").exists()


def test_a_fleenav_dataset_needs_task_fleenav(tmp_path, capsys):
    from pbrl.data import EpisodeRecorder
    from tests.data.episodes import FLEENAV, synthetic_episode

    path = tmp_path / "flee.mcap"
    with EpisodeRecorder(path, task="fleenav", objectives=FLEENAV) as rec:
        for i in range(3):
            rec.write_episode(synthetic_episode(4, k=3, seed=i, resolution=8))
    labels = _labels(
        tmp_path / "l.json", [{"first": 0, "second": 2, "label": "second"}], task="fleenav", objectives=FLEENAV
    )
    _refused(
        tmp_path,
        capsys,
        "records task 'fleenav' but task=objectnav (pass task=fleenav)",
        "method=pairwise",
        f"dataset={path}",
        f"labels={labels}",
    )
    saved = _infer(
        tmp_path,
        capsys,
        "method=pairwise",
        "task=fleenav",
        f"dataset={path}",
        f"labels={labels}",
        "comparisons.num_particles=300",
    )
    assert saved["objectives"] == FLEENAV and len(saved["w"]) == 3


def test_suggested_next_queries_are_new_and_most_informative(synthetic, tmp_path, capsys):
    """suggest=N: the next queries on the dataset's episodes by expected information, none asked before."""
    from pbrl.preferences.active import pairwise_information
    from pbrl.preferences.dataset_queries import _posterior_samples, suggest_queries

    asked = [{"first": 0, "second": 1, "label": "first"}, {"first": 2, "second": 3, "label": "second"}]
    labels = _labels(tmp_path / "l.json", asked)
    saved = _infer(
        tmp_path,
        capsys,
        "method=pairwise",
        f"dataset={synthetic}",
        f"labels={labels}",
        "suggest=3",
        "comparisons.num_particles=300",
    )
    sugg = saved["suggested_queries"]
    assert len(sugg) == 3 and all(len(q["first"]) == len(q["second"]) == 1 for q in sugg)
    pairs = [frozenset((q["first"][0], q["second"][0])) for q in sugg]
    assert len(set(pairs)) == 3 and not {frozenset((0, 1)), frozenset((2, 3))} & set(pairs)
    info = [q["information"] for q in sugg]
    assert info == sorted(info, reverse=True) and info[0] > 0
    # the best suggestion is the arg-max of the information over every pair not asked yet
    ds, lab = DatasetEpisodes.read(synthetic), read_labels_file(labels)
    samples = _posterior_samples(ds, lab, "pairwise", PairwiseLearner(), np.random.default_rng(0))
    r = [ds.sub_rewards[f"syn.mcap:{i}"] for i in range(6)]
    scores = {
        frozenset((i, j)): float(pairwise_information(samples, r[i][None], r[j][None])[0])
        for i in range(6)
        for j in range(i + 1, 6)
        if frozenset((i, j)) not in (frozenset((0, 1)), frozenset((2, 3)))
    }
    assert pairs[0] == max(scores, key=scores.get)
    # group queries: M distinct episodes per side, never a query already in the file
    grp = read_labels_file(_labels(tmp_path / "g.json", [{"first": [0, 1], "second": [2, 3], "label": "skip"}]))
    out = suggest_queries(ds, grp, "group", num=2)
    assert len(out) == 2
    for q in out:
        ids = q["first"] + q["second"]
        assert len(q["first"]) == 2 and len(set(ids)) == 4
        assert {frozenset(q["first"]), frozenset(q["second"])} != {frozenset((0, 1)), frozenset((2, 3))}


def test_labels_are_read_in_the_checkpoints_units(synthetic, tmp_path, capsys):
    """dataset= labels= checkpoint=: the learner reads s_k · r_k of the dataset's episodes (the
    prompt's units; reward_scale is not part of them); without checkpoint= the raw sums."""
    from pbrl.modules import make_actor_critic
    from pbrl.training.checkpoint import save_checkpoint

    model = make_actor_critic({"visual_encoder": {"name": "state_mlp"}}, num_objectives=5, num_actions=6, state_dim=3)
    scales = [4.0, 1.0, 2.0, 1.0, 0.5]
    cfg = {"env": {"task": "objectnav"}, "algo": {"reward_scale": 0.5, "objective_scales": scales}}
    ckpt = save_checkpoint(tmp_path / "c.pt", model=model, optimizer=None, counters={"frames": 10}, config=cfg)
    ds = DatasetEpisodes.read(synthetic)
    ids = sorted(int(k.rpartition(":")[2]) for k in ds.sub_rewards)
    queries = [{"first": [ids[0]], "second": [ids[1]], "label": "first"}]
    queries += [{"first": [ids[2]], "second": [ids[3]], "label": "second"}]
    labels = write_labels_file(tmp_path / "l.json", task="objectnav", objectives=OBJECTNAV, queries=queries, dataset=ds)
    args = ["method=pairwise", f"dataset={synthetic}", f"labels={labels}", "comparisons.num_particles=300"]
    units = np.array(scales)
    r = {i: ds.sub_rewards[f"{synthetic.name}:{i}"] for i in ids}
    for extra, u, mode in (
        ([f"checkpoint={ckpt}"], units, "policy (auto)"),
        ([f"checkpoint={ckpt}", "comparisons.units=policy"], units, "policy"),
        ([f"checkpoint={ckpt}", "comparisons.units=raw"], np.ones(5), "raw"),
        ([], np.ones(5), "raw (no checkpoint: no training reward)"),
    ):
        saved = _infer(tmp_path, capsys, *args, *extra, "overwrite=true")
        assert saved["metadata"]["units"]["mode"] == mode
        direct = PairwiseLearner(num_particles=300, seed=0).fit(
            PairwiseComparisons(
                np.stack([r[ids[0]], r[ids[2]]]) * u, np.stack([r[ids[1]], r[ids[3]]]) * u, np.array([1, 0]), OBJECTNAV
            )
        )
        np.testing.assert_allclose(saved["w"], direct.weights, atol=1e-12)
