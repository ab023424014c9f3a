"""The saved session (labels JSON): answered group comparisons, instructions, demonstrations and
estimates, with the task and objectives they belong to, so a reload can refuse a session of
another task before anything on the running server changes."""

from __future__ import annotations

import numpy as np

from pbrl.preferences.comparisons import GroupComparisons, GroupQuery
from pbrl.preferences.estimate import WeightEstimate

FORMAT, VERSION = "pbrl-serve-session", 1
LABEL_NAMES = {1: "left", 0: "right", -1: "cant_tell"}
LABEL_VALUES = {v: k for k, v in LABEL_NAMES.items()}


class SessionFileError(ValueError):
    """A session file that cannot be loaded into this server (other task, other K, malformed)."""


def session_record(state, files: dict | None = None) -> dict:
    """The JSON record of the server's current session."""
    s = state.comparison
    comparisons = []
    if s is not None:
        d = s.data
        for n in range(len(d)):
            q = d.queries[n] if d.queries is not None else None
            comparisons.append(
                {
                    "label": LABEL_NAMES[int(d.labels[n])],
                    "episode_seed": s.episode_seed(n),
                    "sub_rewards_first": d.sub_rewards_first[n].tolist(),
                    "sub_rewards_second": d.sub_rewards_second[n].tolist(),
                    **(
                        {}
                        if q is None
                        else {
                            "weights_first": q.weights_first.tolist(),
                            "weights_second": q.weights_second.tolist(),
                            "normal": q.normal.tolist(),
                            "b_high": q.b_high,
                            "b_low": q.b_low,
                        }
                    ),
                }
            )
    return {
        "format": FORMAT,
        "version": VERSION,
        "task": state.policy.task,
        "objectives": list(state.policy.objectives),
        "checkpoint_sha256": state.policy.sha256,
        "group_size": None if s is None else s.group_size,
        "num_queries": None if s is None else s.num_queries,
        "comparisons": comparisons,
        "instructions": list(state.instructions),
        "demonstrations": list(state.demo_files),
        "estimates": {
            k: {"weights": e.weights.tolist(), "std": None if e.std is None else e.std.tolist(), "method": e.method}
            for k, e in state.estimates.items()
        },
        "files": dict(files or {}),
    }


def read_session(folder, name: str, policy) -> dict:
    """Parse and check a saved session for ``policy``'s task; the comparisons as GroupComparisons."""
    rec = folder.read_json(name)
    if not isinstance(rec, dict) or rec.get("format") != FORMAT:
        raise SessionFileError(f"{name!r} is not a pbrl serve session file (format {FORMAT!r} expected)")
    if rec.get("version") != VERSION:
        raise SessionFileError(
            f"{name!r} has session format version {rec.get('version')!r}; this server reads {VERSION}"
        )
    objectives = tuple(policy.objectives)
    if rec.get("task") != policy.task or tuple(rec.get("objectives") or ()) != objectives:
        raise SessionFileError(
            f"{name!r} is a session of task {rec.get('task')!r} with K={len(rec.get('objectives') or [])} objectives "
            f"{rec.get('objectives')}; this server runs {policy.task!r} with K={len(objectives)} {list(objectives)}. "
            "Nothing was loaded."
        )
    k = len(objectives)
    rows = rec.get("comparisons") or []
    try:
        m = int(rec["group_size"]) if rows else 1
        r1 = np.asarray([c["sub_rewards_first"] for c in rows], dtype=np.float64).reshape(len(rows), m, k)
        r2 = np.asarray([c["sub_rewards_second"] for c in rows], dtype=np.float64).reshape(len(rows), m, k)
        labels = np.asarray([LABEL_VALUES[c["label"]] for c in rows], dtype=np.int64)
        queries = None
        if rows and all("normal" in c for c in rows):
            queries = tuple(
                GroupQuery(
                    np.asarray(c["normal"]),
                    float(c["b_high"]),
                    float(c["b_low"]),
                    np.asarray(c["weights_first"]),
                    np.asarray(c["weights_second"]),
                )
                for c in rows
            )
        data = GroupComparisons(r1, r2, labels, queries, objectives)
    except (KeyError, TypeError, ValueError) as e:
        raise SessionFileError(
            f"{name!r} has malformed comparisons ({type(e).__name__}: {e}); nothing was loaded"
        ) from None
    instructions = rec.get("instructions") or []
    demos = rec.get("demonstrations") or []
    if not all(isinstance(i, dict) for i in instructions) or not all(isinstance(d, str) for d in demos):
        raise SessionFileError(f"{name!r} has malformed instructions or demonstrations; nothing was loaded")
    for d in demos:
        folder.resolve(d)  # a session cannot point outside the data folder
    estimates = {}
    try:
        for source, e in (rec.get("estimates") or {}).items():
            estimates[source] = WeightEstimate(
                weights=np.asarray(e["weights"]),
                method=str(e["method"]),
                std=None if e.get("std") is None else np.asarray(e["std"]),
                objectives=objectives,
            )
    except (KeyError, TypeError, ValueError) as e:
        raise SessionFileError(f"{name!r} has malformed estimates ({e}); nothing was loaded") from None
    return {**rec, "comparisons": data, "instructions": instructions, "demonstrations": demos, "estimates": estimates}
