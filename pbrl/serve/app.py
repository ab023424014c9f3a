"""``pbrl serve``: the FastAPI app of the web interface (paper Sec. 3.3 and 4.2, "Human Evaluation").

Three ways for a person to say what they want – drive the robot (demonstration), compare groups
of trajectories (Algorithm 1), or type an instruction (LanguageLearner) – then see the policy's
behaviour under the inferred weights beside uniform weights, save the weights and the session,
and reload a session later. The page (``static/``) is plain HTML/JS; it puts server data on the
page through ``textContent`` only. Every request body is a pydantic model
(:mod:`pbrl.serve.schemas`); every file path is resolved inside the data folder
(:class:`pbrl.serve.data_folder.DataFolder`). Who may connect, the Host header and the body size
are checked before a request reaches a route (:mod:`pbrl.serve.security`); background work goes
through one bounded job queue (:class:`pbrl.serve.jobs.JobBoard`, 429 when full) and the rollout
cache and the GIF folder are bounded.
"""

from __future__ import annotations

import hashlib
import logging
import os
import threading
from pathlib import Path

import numpy as np
from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.middleware.trustedhost import TrustedHostMiddleware

from pbrl.configs import to_plain
from pbrl.envs.tasks.navigation import ACTIONS
from pbrl.preferences.estimate import WeightEstimate
from pbrl.preferences.group import GroupComparisonLearner
from pbrl.serve import schemas
from pbrl.serve.comparison import AnswerError, ComparisonSession
from pbrl.serve.data_folder import DataFolder, UnsafePathError
from pbrl.serve.dataset_labels import DatasetLabelSession, EpisodeViews, default_labels_path, open_labelling_source
from pbrl.serve.demonstration import DemonstrationDrive
from pbrl.serve.evaluation import AnswersBoard, EvaluationFileError, EvaluationSession
from pbrl.serve.jobs import JobBoard, JobQueueFull
from pbrl.serve.media import map_extent, png_data_url, prune_files, save_episode_gif, save_house_map
from pbrl.serve.policy_runner import PolicyRunner, Trajectory, load_served_policy
from pbrl.serve.recording import record_trajectories
from pbrl.serve.security import BodySizeLimitMiddleware, TokenMiddleware, access_token, trusted_hosts
from pbrl.serve.session_file import SessionFileError, read_session, session_record

STATIC = Path(__file__).resolve().parent / "static"
log = logging.getLogger(__name__)
RANDOM_POLICY_WARNING = (
    "No checkpoint: this is a randomly initialised policy. Its behaviour and the weights "
    "inferred from it mean nothing; use it only to try the flows. Start with "
    "`pbrl serve checkpoint=<path>` for a trained policy."
)
DATASET_RANDOM_POLICY_WARNING = (
    "No checkpoint: Compare shows the dataset's own recorded episodes and the labels do not depend on "
    "a policy; Demonstrate and Instruct roll out a randomly initialised one (meaningless behaviour). "
    "Add checkpoint=<path> for a trained policy."
)


def policy_warning(randomly_initialised: bool, *, dataset_mode: bool) -> str | None:
    """The page's banner: none for a trained policy; without one, what does and does not depend on it."""
    if not randomly_initialised:
        return None
    return DATASET_RANDOM_POLICY_WARNING if dataset_mode else RANDOM_POLICY_WARNING


def estimate_view(est: WeightEstimate | None, objectives) -> dict | None:
    if est is None:
        return None
    return {
        "objectives": list(objectives),
        "weights": est.weights.tolist(),
        "std": None if est.std is None else est.std.tolist(),
        "method": est.method,
        "num_queries": est.num_queries,
    }


def labelling_source(cfg):
    """The dataset and labels file of ``pbrl serve dataset=…`` (None without ``dataset=``), checked
    against each other (nothing is written)."""
    if not cfg["dataset"]:
        if cfg["labels"]:
            raise ValueError("labels= is the labels file of dataset=: give dataset=<episodes.mcap> with it")
        return None
    labels = cfg["labels"] or default_labels_path(cfg["data_dir"], cfg["dataset"])
    return open_labelling_source(str(cfg["dataset"]), labels, cfg["labeller"])


def configured_weights(cfg, objectives) -> dict[str, np.ndarray]:
    """Named weight vectors for the evaluation from ``evaluate.weights`` and ``evaluate.weights_file``
    (JSON data: ``{name: [w_1, …, w_K]}`` or ``{name: {objective: w}}``), each checked to lie on Δ_K."""
    import json

    from pbrl.modules.simplex import validate_weights

    raw = dict(to_plain(cfg["evaluate"]["weights"] or {}))
    if cfg["evaluate"]["weights_file"]:
        path = Path(str(cfg["evaluate"]["weights_file"])).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"evaluate.weights_file={path} does not exist")
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ValueError(f"evaluate.weights_file={path} is not JSON ({e})") from None
        if not isinstance(record, dict):
            raise ValueError(f"evaluate.weights_file={path} must hold an object {{name: weights}}")
        for name, w in record.items():
            if name in raw:
                raise ValueError(f"method {name!r} is in both evaluate.weights and evaluate.weights_file")
            raw[name] = w
    out = {}
    for name, w in raw.items():
        if not isinstance(name, str) or not schemas.re_name(name):
            raise ValueError(f"evaluate weights name {name!r} must be a plain name (letters, digits, _ and -)")
        if name in BUILT_IN_METHODS:
            raise ValueError(f"evaluate weights name {name!r} is a built-in method; choose another name")
        if isinstance(w, dict):
            unknown = sorted(set(w) - set(objectives))
            if unknown:
                raise ValueError(
                    f"evaluate weights {name!r} name unknown objectives {unknown}; this policy has {list(objectives)}"
                )
            w = [w.get(o, 0.0) for o in objectives]
        out[name] = validate_weights(w, len(objectives), name=f"evaluate weights {name!r}")
    return out


#: evaluation methods the session provides: name -> where the weights come from
BUILT_IN_METHODS = {
    "demonstration": "demonstrate",
    "comparisons": "compare",
    "instruction": "instruct",
    "scenario_language": "the language learner on the scenario's text",
    "uniform": "uniform weights",
}


class ServeState:
    """Everything one running app holds: the policy, the data folder and the flows' state."""

    def __init__(self, cfg, runner: PolicyRunner | None = None):
        cfg = to_plain(cfg)  # a copy: the task of a dataset's random policy is set below
        self.cfg = cfg
        self.folder = DataFolder(cfg["data_dir"])
        self.source = labelling_source(cfg)  # dataset mode: Compare labels the dataset's episodes
        if self.source is not None and not cfg["checkpoint"]:
            cfg["env"]["task"] = self.source.dataset.task  # the random policy's task follows the dataset
        self.jobs = JobBoard(
            max_pending=int(cfg["jobs"]["max_pending"]), keep_finished=int(cfg["jobs"]["keep_finished"])
        )
        self.runner = runner or PolicyRunner(
            load_served_policy(cfg["checkpoint"], cfg["env"], cfg["model"]), cache_size=int(cfg["rollout_cache_size"])
        )
        self.policy = self.runner.policy
        self._media_lock = threading.Lock()
        self.demo = DemonstrationDrive(self.runner)
        self.demo_files: list[str] = []
        self.comparison: ComparisonSession | None = None
        self.instructions: list[dict] = []
        self.estimates: dict[str, WeightEstimate] = {}
        self.lock = threading.RLock()
        self._language = None
        self._houses: dict = {}
        self.labelling: DatasetLabelSession | None = None
        self.episode_views = None
        try:
            self._check_against_policy(cfg)
        except BaseException:
            self.runner.close()  # refused after the policy was built: its simulation thread ends too
            raise

    def _check_against_policy(self, cfg) -> None:
        """What needs the policy's task and objectives: the dataset's must match; the evaluation's weights."""
        if self.source is not None:
            ds = self.source.dataset
            if (ds.task, tuple(ds.objectives)) != (self.policy.task, tuple(self.policy.objectives)):
                raise ValueError(
                    f"dataset {cfg['dataset']} records task {ds.task!r} with objectives "
                    f"{list(ds.objectives)}, but the checkpoint's policy is {self.policy.task!r} with "
                    f"{list(self.policy.objectives)}"
                )
            self.episode_views = EpisodeViews(ds, self.folder, self.house_map_of)
        self.eval_weights = configured_weights(cfg, self.policy.objectives)
        self.eval_board = AnswersBoard(self.folder.resolve(str(cfg["evaluate"]["dir"])))
        self.evaluation: EvaluationSession | None = None

    # ------------------------------------------------------------------ media
    def house_map(self, house) -> dict:
        name = f"cache/maps/{house.preset}-{house.seed}.png"
        path = self.folder.resolve(name)
        if not path.exists():
            save_house_map(house, path)
        return {"url": f"/data/{name}", "extent": map_extent(house)}

    def house_map_of(self, info: dict | None) -> dict:
        """The map of a recorded episode's house (``{preset, seed, width, depth}`` of its start message):
        the procedural house regenerated from preset and seed; a house that cannot be (another
        source, other dimensions) gets a blank map of its size, on which the path is still drawn."""
        from pbrl.envs.houses.generator import generate_house
        from pbrl.serve.media import MAP_MARGIN

        if not info:
            return {"url": None, "extent": None}
        key = (info.get("preset"), info.get("seed"))
        if key not in self._houses:
            try:
                house = generate_house(int(info["seed"]), str(info["preset"]))
                same = abs(house.width - float(info["width"])) < 1e-6 and abs(house.depth - float(info["depth"])) < 1e-6
                self._houses[key] = house if same else None
            except Exception:  # not a procedural preset: no map image, the path is still drawn
                self._houses[key] = None
        house = self._houses[key]
        if house is not None:
            return self.house_map(house)
        w, d = float(info.get("width") or 0), float(info.get("depth") or 0)
        return {"url": None, "extent": [-MAP_MARGIN, w + MAP_MARGIN, -MAP_MARGIN, d + MAP_MARGIN] if w and d else None}

    def trajectory_view(self, t: Trajectory) -> dict:
        key = hashlib.sha1(f"{np.round(t.weights, 6).tolist()}|{t.episode_seed}|{len(t.actions)}".encode()).hexdigest()[
            :16
        ]
        name = f"cache/rollouts/{key}.gif"
        path = self.folder.resolve(name)
        if path.exists():
            os.utime(path)  # recently used: pruned last
        else:
            save_episode_gif(t.frames, path)
            with self._media_lock:
                prune_files(path.parent, int(self.cfg["media"]["max_files"]))
        return {
            "gif": f"/data/{name}",
            "path": t.path.tolist(),
            "map": self.house_map(t.house),
            "weights": t.weights.tolist(),
            "sub_rewards": dict(zip(self.policy.objectives, t.sub_rewards.tolist())),
            "steps": int(len(t.actions)),
            "goal": t.goal,
            "episode_seed": t.episode_seed,
            "metrics": t.info.get("metrics", {}),
        }

    # ------------------------------------------------------------------ learners
    def group_learner(self) -> GroupComparisonLearner:
        c = self.cfg["compare"]
        return GroupComparisonLearner(
            alpha=float(c["alpha"]),
            delta=float(c["delta"]),
            estimator="posterior_mean",
            num_particles=int(c["num_particles"]),
            seed=int(c["seed"]),
        )

    def learner_for(self, group_size: int):
        """What the dataset labelling refits after each answer: pairwise (M = 1) or group comparisons,
        with the settings of ``compare.*`` (as ``pbrl infer method=pairwise|group`` with the same ones)."""
        from pbrl.preferences.pairwise import PairwiseLearner

        c = self.cfg["compare"]
        if int(group_size) == 1:
            return PairwiseLearner(
                estimator="posterior_mean", num_particles=int(c["num_particles"]), seed=int(c["seed"])
            )
        return self.group_learner()

    def new_labelling(self, group_size=None, num_queries=None, active=None) -> DatasetLabelSession:
        c = self.cfg["compare"]
        source = labelling_source(self.cfg)  # what is on disk now (every answer was autosaved there)
        queries = source.queries
        m = int(group_size or (len(queries[0].first) if queries else c["group_size"]))
        return DatasetLabelSession(
            source,
            self.learner_for,
            group_size=m,
            num_queries=int(num_queries or c["num_queries"]),
            active=bool(c["active"] if active is None else active),
            stop_std=float(c["stop_std"]),
            min_information=float(c["min_information"]),
            seed=int(c["seed"]),
        )

    def labelling_view(self) -> dict:
        s = self.labelling
        ds = self.source.dataset
        base = {
            "source": "dataset",
            "dataset": ds.name,
            "labels_file": str(self.source.labels_path),
            "labeller": self.source.labeller,
            "episodes": len(ds.sub_rewards),
        }
        if s is None:
            return {**base, "status": "idle"}
        with s._lock:
            shown = s.shown
            view = {
                **base,
                "status": s.status,
                "progress": vars(s.progress).copy(),
                "num_answers": len(s.mine()),
                "num_queries": s.num_queries,
                "group_size": s.group_size,
                "active": s.active,
                "stop_reason": s.stop_reason,
                "error": s.error,
                "answers": s.labels,
                "estimate": estimate_view(s.estimate, self.policy.objectives),
                "history": list(s.estimates),
                "labels_in_file": len(s.queries),
            }
        view["query"] = (
            None
            if shown is None
            else {
                "index": shown.index,
                "information": shown.information,
                "left": [self.episode_views.view(k) for k in shown.first],
                "right": [self.episode_views.view(k) for k in shown.second],
            }
        )
        return view

    def new_comparison(self, group_size=None, num_queries=None, active=None) -> ComparisonSession:
        c = self.cfg["compare"]
        return ComparisonSession(
            self.runner,
            self.group_learner(),
            group_size=int(group_size or c["group_size"]),
            num_queries=int(num_queries or c["num_queries"]),
            active=bool(c["active"] if active is None else active),
            num_candidates=int(c["num_candidates"]),
            gap=float(c["gap"]),
            stop_std=float(c["stop_std"]),
            min_information=float(c["min_information"]),
            seed=int(c["seed"]),
        )

    def language_learner(self):
        if self._language is None:
            from pbrl.preferences.language import LanguageLearner

            c = self.cfg["language"]
            if c["backend"] == "offline":
                from pbrl.preferences.embedding_backend import EmbeddingBackend

                backend = EmbeddingBackend()
            elif c["backend"] == "chat":
                from pbrl.preferences.chat_completions import ChatCompletionsBackend

                backend = ChatCompletionsBackend(c["base_url"], c["model"], os.environ.get(c["api_key_env"]))
            else:
                raise ValueError(f"unknown language backend {c['backend']!r}; choose 'offline' or 'chat'")
            self._language = LanguageLearner(backend, task=self.policy.task, variant=c["variant"])
        return self._language

    def comparison_view(self) -> dict:
        if self.source is not None:
            return self.labelling_view()
        s = self.comparison
        if s is None:
            return {"status": "idle"}
        with s._lock:
            shown = s.shown
            view = {
                "status": s.status,
                "progress": vars(s.progress).copy(),
                "num_answers": len(s.data),
                "num_queries": s.num_queries,
                "group_size": s.group_size,
                "active": s.active,
                "stop_reason": s.stop_reason,
                "error": s.error,
                "answers": [{1: "left", 0: "right", -1: "cant_tell"}[int(y)] for y in s.data.labels],
                "estimate": estimate_view(s.estimate, self.policy.objectives),
                "history": list(s.estimates),
            }
        view["query"] = (
            None
            if shown is None
            else {
                "index": shown.index,
                "information": shown.information,
                "left": [self.trajectory_view(t) for t in shown.first],
                "right": [self.trajectory_view(t) for t in shown.second],
            }
        )
        return view

    def evaluation_methods(self) -> dict[str, np.ndarray | None]:
        """The methods an evaluation can compare now (weights; None: inferred when the evaluation starts)."""
        out: dict[str, np.ndarray | None] = {}
        for name, source in (("demonstration", "demonstrate"), ("comparisons", "compare"), ("instruction", "instruct")):
            if source in self.estimates:
                out[name] = self.estimates[source].weights
        out["scenario_language"] = None
        k = len(self.policy.objectives)
        out["uniform"] = np.full(k, 1.0 / k)
        out.update(self.eval_weights)
        return out

    def evaluation_view(self) -> dict:
        s = self.evaluation
        table = self.eval_board.table()
        files = {
            "answers": str(self.eval_board.answers_path.relative_to(self.folder.root)),
            "win_rates": str(self.eval_board.win_rates_path.relative_to(self.folder.root)),
        }
        if s is None:
            return {"status": "idle", "win_rates": table, "files": files}
        with s._lock:
            shown = s.shown
            view = {
                "status": s.status,
                "progress": vars(s.progress).copy(),
                "num_answers": len(s.answered),
                "num_questions": s.num_questions,
                "error": s.error,
                "win_rates": table,
                "files": files,
                "scenario": {"key": s.scenario.key, "name": s.scenario.name, "description": s.scenario.description},
                "num_methods": len(s.methods),
            }
            if s.status == "done":  # revealed only when every question is answered
                view["answers"] = [
                    {k: a[k] for k in ("question", "episode_seed", "shown", "chosen", "position", "sub_rewards")}
                    for a in s.answered
                ]
        if shown is not None:
            options = []
            for n, t in enumerate(shown.trajectories):  # blinded: no method name, no weights
                v = self.trajectory_view(t)
                options.append(
                    {
                        "label": chr(ord("A") + n),
                        "gif": v["gif"],
                        "path": v["path"],
                        "map": v["map"],
                        "steps": v["steps"],
                        "goal": v["goal"],
                        "sub_rewards": v["sub_rewards"],
                    }
                )
            view["question"] = {"index": shown.index, "episode_seed": shown.episode_seed, "options": options}
        else:
            view["question"] = None
        return view

    def demo_view(self, v: dict) -> dict:
        return {
            **{k: v[k] for k in ("path", "steps", "done", "sub_rewards", "goal", "episode_seed", "max_steps")},
            "frame": png_data_url(v["frame"]),
            "map": self.house_map(v["house"]),
        }


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse(status_code=status, content={"detail": message})


def _status_handler(status: int):
    async def handler(request: Request, exc: Exception) -> JSONResponse:
        return _error(status, str(exc))

    return handler


def check_serve_config(cfg) -> str | None:
    """Validate what ``pbrl serve`` was asked for, before any policy or env is built; the access token
    every request must carry (None on loopback without ``token=``)."""
    from pbrl.serve.security import ServeConfigError

    cfg = to_plain(cfg)
    try:
        port = int(cfg["port"])
    except (TypeError, ValueError):
        raise ServeConfigError(f"port must be an integer, got {cfg['port']!r}") from None
    if not 0 <= port <= 65535:
        raise ServeConfigError(f"port must be in 0..65535, got {port}")
    for key, low in (
        ("max_body_bytes", 1024),
        ("rollout_cache_size", 1),
        ("jobs.max_pending", 1),
        ("jobs.keep_finished", 0),
        ("media.max_files", 16),
    ):
        node = cfg
        for part in key.split("."):
            node = node[part]
        try:
            ok = int(node) >= low
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ServeConfigError(f"{key} must be an integer >= {low}, got {node!r}")
    data_dir = Path(str(cfg["data_dir"])).expanduser()
    existing = next((p for p in (data_dir, *data_dir.parents) if p.exists()), None)
    if existing is not None and (not existing.is_dir() or not os.access(existing, os.W_OK | os.X_OK)):
        raise ServeConfigError(f"data_dir={cfg['data_dir']} is not writable ({existing} is not a writable folder)")
    if cfg["checkpoint"] and not Path(str(cfg["checkpoint"])).exists():
        raise FileNotFoundError(f"checkpoint {cfg['checkpoint']} does not exist")
    for key in ("evaluate.questions",):
        try:
            ok = int(cfg["evaluate"]["questions"]) >= 1
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ServeConfigError(f"{key} must be an integer >= 1, got {cfg['evaluate']['questions']!r}")
    token = access_token(str(cfg["host"]), bool(cfg["allow_remote"]), cfg["token"])
    source = labelling_source(cfg)  # the dataset and its labels file, checked against each other
    if source is not None and source.existing is None:
        from pbrl.configs.checks import check_writable

        check_writable(source.labels_path, "labels")
    from pbrl.serve.evaluation import read_answers

    read_answers(data_dir / str(cfg["evaluate"]["dir"]) / "answers.csv")  # an answers file we can continue
    return token


def create_app(cfg, runner: PolicyRunner | None = None, token: str | None = None) -> FastAPI:
    """The app for a composed serve config (``pbrl/configs/serve.yaml``); ``token``: the access token
    every request must carry (default: as :func:`check_serve_config` decides from ``cfg``)."""
    cfg = to_plain(cfg)
    token = check_serve_config(cfg) if token is None else token
    state = ServeState(cfg, runner)
    app = FastAPI(title="pbrl – Promptable Behaviors", docs_url=None, redoc_url=None)
    app.state.pbrl = state
    app.state.token = token
    # outermost first: Host header, then the token, then the body size
    app.add_middleware(BodySizeLimitMiddleware, max_bytes=int(cfg["max_body_bytes"]))
    if token is not None:
        app.add_middleware(TokenMiddleware, token=token)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=trusted_hosts(str(cfg["host"]), cfg["trusted_hosts"]))

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError):
        parts = []
        for e in exc.errors():
            where = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
            parts.append(f"{where}: {e.get('msg', 'invalid')}".replace("Value error, ", ""))
        return _error(422, "invalid request – " + "; ".join(parts))

    # errors the flows raise, as the HTTP status the page shows them with (most specific first)
    for exc_type, status in (
        (UnsafePathError, 400),
        (AnswerError, 409),
        (SessionFileError, 400),
        (EvaluationFileError, 409),
        (FileNotFoundError, 404),
        (FileExistsError, 409),
        (ValueError, 400),
        (JobQueueFull, 429),
    ):
        app.add_exception_handler(exc_type, _status_handler(status))

    app.mount("/static", StaticFiles(directory=STATIC), name="static")

    @app.get("/")
    def index():
        return FileResponse(STATIC / "index.html")

    @app.get("/data/{name:path}")
    def data_file(name: str):
        path = state.folder.resolve(name)
        if not path.is_file():
            raise FileNotFoundError(f"no file {name!r} in the data folder")
        return FileResponse(path)

    @app.get("/api/status")
    def status():
        p = state.policy
        return {
            "task": p.task,
            "objectives": list(p.objectives),
            "actions": list(ACTIONS),
            "randomly_initialised": p.randomly_initialised,
            "warning": policy_warning(p.randomly_initialised, dataset_mode=state.source is not None),
            "checkpoint": p.checkpoint,
            "sha256": p.sha256,
            "step": p.step,
            "compare": {
                "group_size": int(cfg["compare"]["group_size"]),
                "num_queries": int(cfg["compare"]["num_queries"]),
                "active": bool(cfg["compare"]["active"]),
            },
            "language_backend": str(cfg["language"]["backend"]),
            "data_dir": str(state.folder.root),
            "dataset": None
            if state.source is None
            else {
                "name": state.source.dataset.name,
                "episodes": len(state.source.dataset.sub_rewards),
                "labels_file": str(state.source.labels_path),
                "labeller": state.source.labeller,
                "labels_in_file": len(state.source.queries),
                "group_size": len(state.source.queries[0].first) if state.source.queries else None,
                "warnings": list(state.source.dataset.warnings),
            },
        }

    # ---------------------------------------------------------------- demonstrate
    @app.post("/api/demo/reset")
    def demo_reset(body: schemas.DemoReset):
        seed = body.seed if body.seed is not None else int(cfg["env"]["seed"] or 0) + len(state.demo_files)
        return state.demo_view(state.demo.reset(seed))

    @app.post("/api/demo/step")
    def demo_step(body: schemas.DemoStep):
        return state.demo_view(state.demo.step(body.action))

    @app.post("/api/demo/finish")
    def demo_finish():
        episode = state.demo.episode()
        trajectory = state.demo.trajectory()
        with state.lock:
            i = len(state.demo_files)
            while state.folder.resolve(f"demonstrations/demo-{i:03d}.mcap").exists():
                i += 1
            name = f"demonstrations/demo-{i:03d}.mcap"
            state.demo_files.append(name)
        tmp = state.folder.temporary_beside(name)
        try:  # a unique hidden temporary file, renamed when complete
            record_trajectories(tmp, [trajectory], state.runner, "demonstration")
            os.replace(tmp, state.folder.resolve(name))
        except BaseException:
            with state.lock:
                state.demo_files.remove(name)
            raise
        finally:
            tmp.unlink(missing_ok=True)

        def infer(job):
            from pbrl.preferences.demonstration import DemonstrationLearner

            job.message = "fitting w to the demonstration (Eq. 1)"
            learner = DemonstrationLearner(
                state.policy.actor_critic,
                num_starts=int(cfg["demonstration"]["num_starts"]),
                max_steps=int(cfg["demonstration"]["max_steps"]),
                objectives=state.policy.objectives,
            )
            est = learner.fit(episode)
            state.estimates["demonstrate"] = est
            job.advance(1)
            return {"estimate": estimate_view(est, state.policy.objectives), "file": name}

        job = state.jobs.start("demonstration", 1, infer)
        return {"file": name, "job": job.view()}

    # ---------------------------------------------------------------- compare
    @app.post("/api/compare/start")
    def compare_start(body: schemas.CompareStart):
        if state.source is not None:  # dataset mode: pairs / groups of the dataset's episodes
            with state.lock:
                if state.labelling is not None:
                    state.labelling.cancel()
                state.labelling = state.new_labelling(body.group_size, body.num_queries, body.active)
                state.labelling.start()
            return state.comparison_view()
        with state.lock:  # a query still being prepared for the previous session is discarded
            if state.comparison is not None:
                state.comparison.cancel()
            state.comparison = state.new_comparison(body.group_size, body.num_queries, body.active)
            state.comparison.start()
        return state.comparison_view()

    @app.get("/api/compare/state")
    def compare_state():
        return state.comparison_view()

    @app.post("/api/compare/answer")
    def compare_answer(body: schemas.CompareAnswer):
        if state.source is not None:  # the answer is in the labels file before this returns
            if state.labelling is None:
                raise AnswerError("no labelling session: press Start first")
            est = state.labelling.answer(body.query, body.choice)
            if est is not None:  # "comparisons" for Behaviour, Save weights and Evaluate
                state.estimates["compare"] = est
            return state.comparison_view()
        s = state.comparison
        if s is None:
            raise AnswerError("no comparison session: press Start first")
        est = s.answer(body.query, body.choice)
        if est is not None:
            state.estimates["compare"] = est
        state.folder.write_json("sessions/autosave/labels.json", session_record(state), overwrite=True)
        return state.comparison_view()

    # ---------------------------------------------------------------- instruct
    @app.post("/api/instruct")
    def instruct(body: schemas.Instruction):
        est = state.language_learner().fit(body.instruction)
        reply = str(est.info.get("reply", ""))
        rationale = reply.split("Answer:")[0].replace("Rationale:", "").strip()
        state.estimates["instruct"] = est
        entry = {
            "instruction": body.instruction,
            "weights": est.weights.tolist(),
            "rationale": rationale,
            "method": est.method,
        }
        state.instructions.append(entry)
        return {**entry, "estimate": estimate_view(est, state.policy.objectives)}

    # ---------------------------------------------------------------- behaviour
    def weights_for(source: str, custom) -> np.ndarray:
        if source == "custom":
            if custom is None:
                raise ValueError("source 'custom' needs weights")
            w = np.asarray(custom, dtype=np.float64)
            k = len(state.policy.objectives)
            with np.errstate(over="ignore", invalid="ignore"):
                total = w.sum() if w.ndim == 1 else np.nan
                ok = (
                    w.shape == (k,)
                    and np.all(np.isfinite(w))
                    and np.all(w >= 0)
                    and np.isfinite(total)
                    and total > 0
                    and np.all(np.isfinite(w / total))
                )
            if not ok:
                shown = ", ".join(f"{x:.3g}" for x in list(custom)[: k + 1]) + (", …" if len(custom) > k + 1 else "")
                raise ValueError(
                    f"weights must be {k} non-negative finite numbers, not all 0, with a finite sum; "
                    f"got {len(custom)} numbers [{shown}]"
                )
            return w / total
        if source not in state.estimates:
            raise ValueError(f"no weights inferred from '{source}' yet: finish that flow first")
        return state.estimates[source].weights

    @app.post("/api/behaviour")
    def behaviour(body: schemas.Behaviour):
        w = weights_for(body.source, body.weights)
        k = len(state.policy.objectives)
        uniform = np.full(k, 1.0 / k)
        n = int(body.episodes or cfg["behaviour"]["episodes"])
        seeds = [int(cfg["behaviour"]["seed"]) + i for i in range(n)]

        def run(job):
            out = {
                "objectives": list(state.policy.objectives),
                "inferred": [],
                "uniform": [],
                "weights": {"inferred": w.tolist(), "uniform": uniform.tolist()},
            }
            for s in seeds:
                for label, weights in (("inferred", w), ("uniform", uniform)):
                    out[label].append(state.trajectory_view(state.runner.rollout(weights, s)))
                    job.advance(1, f"{label} weights, episode seed {s}")
            return out

        return state.jobs.start("behaviour", 2 * n, run).view()

    @app.get("/api/jobs/{job_id}")
    def job(job_id: int):
        try:
            return state.jobs.get(job_id).view()
        except KeyError as e:
            raise HTTPException(404, str(e.args[0])) from None

    # ---------------------------------------------------------------- save / load
    @app.post("/api/save/weights")
    def save_weights(body: schemas.SaveWeights):
        if body.source not in state.estimates:
            raise ValueError(f"no weights inferred from '{body.source}' yet: finish that flow first")
        est = state.estimates[body.source]
        record = {
            "task": state.policy.task,
            "source": body.source,
            "method": est.method,
            "weights": dict(zip(state.policy.objectives, est.weights.tolist())),
            "std": None if est.std is None else dict(zip(state.policy.objectives, est.std.tolist())),
            "num_queries": est.num_queries,
            "checkpoint_sha256": state.policy.sha256,
        }
        name = f"weights/{body.name}.json"
        state.folder.write_json(name, record)
        return {"file": name, "record": record}

    @app.post("/api/save/session")
    def save_session(body: schemas.SaveSession):
        folder = f"sessions/{body.name}"
        try:  # mkdir is atomic: of concurrent saves under one name exactly one gets the folder
            state.folder.claim_folder(folder)
        except FileExistsError:
            raise FileExistsError(f"a session named {body.name!r} already exists; choose another name") from None
        try:
            files = {}
            trajectories = [] if state.comparison is None else state.comparison.answered_trajectories()
            if trajectories:
                files["trajectories"] = f"{folder}/comparisons.mcap"
                tmp = state.folder.temporary_beside(files["trajectories"])
                try:
                    record_trajectories(tmp, trajectories, state.runner, "comparison")
                    os.replace(tmp, state.folder.resolve(files["trajectories"]))
                finally:
                    tmp.unlink(missing_ok=True)
            record = session_record(state, files)
            files["labels"] = f"{folder}/labels.json"
            state.folder.write_json(files["labels"], record)
        except BaseException:
            state.folder.remove_folder(folder)  # nothing half-saved keeps the name
            raise
        return {"files": files}

    @app.post("/api/load/session")
    def load_session(body: schemas.LoadSession):
        record = read_session(state.folder, body.path, state.policy)  # validated before anything changes
        if state.source is not None and len(record["comparisons"]):
            raise SessionFileError(
                f"{body.path!r} holds comparisons of live rollouts, but this server labels the "
                f"episodes of {state.source.dataset.name} (its labels are in "
                f"{state.source.labels_path}); serve without dataset= to continue it. "
                "Nothing was loaded."
            )
        with state.lock:
            data = record["comparisons"]
            if state.comparison is not None:
                state.comparison.cancel()
            if state.source is None:
                state.comparison = state.new_comparison(
                    group_size=data.group_size if len(data) else None, num_queries=record.get("num_queries")
                )
                state.comparison.load(data)
                if state.comparison.estimate is not None:
                    state.estimates["compare"] = state.comparison.estimate
            for source, e in record["estimates"].items():  # instruction / demonstration weights come back too
                if source != "compare":
                    state.estimates[source] = e
            state.instructions = list(record["instructions"])
            state.demo_files = list(record["demonstrations"])
        return {
            "loaded": body.path,
            "compare": state.comparison_view(),
            "instructions": state.instructions,
            "demonstrations": state.demo_files,
        }

    # ---------------------------------------------------------------- evaluate (Table 4)
    @app.get("/api/evaluate/setup")
    def evaluate_setup():
        from pbrl.preferences.scenarios import load_scenarios

        scenarios = [
            {"key": s.key, "name": s.name, "description": s.description} for s in load_scenarios(state.policy.task)
        ]
        methods = [{"name": name, "ready": True} for name in state.evaluation_methods()]
        return {"scenarios": scenarios, "methods": methods, "questions": int(cfg["evaluate"]["questions"])}

    @app.post("/api/evaluate/start")
    def evaluate_start(body: schemas.EvaluateStart):
        from pbrl.preferences.scenarios import load_scenarios

        scenarios = {s.key: s for s in load_scenarios(state.policy.task)}
        if body.scenario not in scenarios:
            raise ValueError(f"unknown scenario {body.scenario!r}; choose one of {sorted(scenarios)}")
        sc = scenarios[body.scenario]
        if tuple(sc.objectives) != tuple(state.policy.objectives):
            raise ValueError(
                f"scenario objectives {list(sc.objectives)} differ from the policy's {list(state.policy.objectives)}"
            )
        available = state.evaluation_methods()
        names = list(dict.fromkeys(body.methods or available))
        missing = [m for m in names if m not in available]
        if missing:
            raise ValueError(f"method(s) {missing} have no weights yet; available now: {list(available)}")
        methods = {}
        for m in names:
            w = available[m]
            if w is None:  # the language learner reads the scenario's own text (the paper's language method)
                w = state.language_learner().fit(sc.instruction or sc.description).weights
            methods[m] = np.asarray(w, dtype=np.float64)
        with state.lock:
            if state.evaluation is not None:
                state.evaluation.cancel()
            runs = len({(r["scenario"], r["time"]) for r in state.eval_board.rows()})
            state.evaluation = EvaluationSession(
                state.runner,
                state.eval_board,
                sc,
                methods,
                num_questions=int(body.questions or cfg["evaluate"]["questions"]),
                seed=int(cfg["evaluate"]["seed"]),
                shuffle_seed=int(cfg["evaluate"]["seed"]) * 1000 + runs,
                evaluator=body.evaluator,
                checkpoint_sha256=state.policy.sha256,
            )
            state.evaluation.start()
        return state.evaluation_view()

    @app.get("/api/evaluate/state")
    def evaluate_state():
        return state.evaluation_view()

    @app.post("/api/evaluate/answer")
    def evaluate_answer(body: schemas.EvaluateAnswer):
        if state.evaluation is None:
            raise AnswerError("no evaluation: press Start first")
        state.evaluation.answer(body.question, body.option)
        return state.evaluation_view()

    return app
