"""``pbrl serve``: the web interface (docs/web_interface.md) with uvicorn, on 127.0.0.1 unless ``host=``
and ``allow_remote=true``.

    pbrl serve checkpoint=runs/x/checkpoints/last.pt port=8000 data_dir=outputs/serve
"""

from __future__ import annotations

import logging

import hydra
from omegaconf import DictConfig

from pbrl.commands import common

log = logging.getLogger("pbrl.serve.app")


def check(c: dict) -> None:
    from pbrl.serve.app import check_serve_config

    check_serve_config(c)
    common.check_checkpoint_files(common.as_list(c["checkpoint"]))


def serve(c: dict) -> dict:
    """Check, build the app, print where it is, run it until stopped."""
    import uvicorn

    from pbrl.serve.app import RANDOM_POLICY_WARNING, check_serve_config, create_app
    from pbrl.serve.security import trusted_hosts

    token = check_serve_config(c)  # before the policy or any env is built
    app = create_app(c, token=token)
    state = app.state.pbrl
    if state.policy.randomly_initialised:
        log.warning("%s", RANDOM_POLICY_WARNING)
    if state.source is not None:
        for w in state.source.dataset.warnings:
            log.warning("%s", w)
        print(
            f"pbrl serve: labelling {len(state.source.dataset.sub_rewards)} episodes of {state.source.dataset.name}; "
            f"answers go to {state.source.labels_path}"
        )
    url = f"http://{c['host']}:{c['port']}/"
    if token is not None:
        log.warning(
            "serving on %s, reachable from other machines; every request needs the access token "
            "(plain HTTP: use it on a trusted network or behind a TLS proxy)",
            c["host"],
        )
        url += f"?token={token}"
        log.info(
            "accepted Host names: %s (add others with trusted_hosts=[...])",
            ", ".join(trusted_hosts(str(c["host"]), c["trusted_hosts"])),
        )
    print(f"pbrl serve: {url}  (data folder {state.folder.root})", flush=True)
    try:
        uvicorn.run(app, host=str(c["host"]), port=int(c["port"]), log_level=str(c["log_level"]))
    finally:
        state.jobs.close()
        state.runner.close()
    return {"stopped": True, "data_dir": str(state.folder.root)}


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="serve")
def app(cfg: DictConfig) -> None:
    common.print_result(serve(common.start(cfg)))


def main(argv: list[str]) -> int:
    return common.run_app(app, "serve", argv)
