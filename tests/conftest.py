import os

import pytest
import torch

os.environ.setdefault("WANDB_MODE", "offline")
os.environ.setdefault("MS_RENDERER_LOG_LEVEL", "error")
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def tiny_house():
    from tests.envs.tiny_house import make_tiny_house

    return make_tiny_house()
