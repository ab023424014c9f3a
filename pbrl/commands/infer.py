"""``pbrl infer``: the reward weights w of one person by one method, saved as JSON (``out``).

    pbrl infer method=demonstration checkpoint=runs/x/last.pt demonstrations=demos.mcap
    pbrl infer method=group dataset=data/episodes.mcap labels=labels.json
    pbrl infer method=language instruction="'I am late, find my phone quickly'"

Input errors (:class:`~pbrl.preferences.infer.InferInputError`) print ``pbrl infer: <what is wrong>``
and exit with status 2, also when called from Python (``PBRL_DEBUG=1``: raised with the traceback).
"""

from __future__ import annotations

import os
import sys

import hydra
from omegaconf import DictConfig

from pbrl.commands import common


def _one_line_on_input_error(fn, *args):
    from pbrl.preferences.infer import InferInputError

    try:
        return fn(*args)
    except InferInputError as e:
        if os.environ.get("PBRL_DEBUG") == "1":
            raise
        print(f"pbrl infer: {e}", file=sys.stderr)
        raise SystemExit(2) from None


def check(c: dict) -> None:
    from pbrl.preferences.infer import check_infer_inputs

    _one_line_on_input_error(check_infer_inputs, c)


def run(c: dict) -> dict:
    """Infer, write ``out``, return its content (also the demo's infer stages)."""
    from pbrl.preferences.infer import run_infer

    return _one_line_on_input_error(run_infer, c)


@hydra.main(version_base="1.3", config_path="pkg://pbrl.configs", config_name="infer")
def app(cfg: DictConfig) -> None:
    common.print_result(run(common.start(cfg)))


def main(argv: list[str]) -> int:
    return common.run_app(app, "infer", argv)
