import pytest


@pytest.fixture(scope="session", autouse=True)
def live_render_device():
    """Keep one env alive for the evaluation tests: while any exists SAPIEN keeps its Vulkan device and
    compiled shaders, so the envs the tests build and drop (load_policy builds one per checkpoint) skip
    lavapipe's slow first frame (~10 s on a loaded CPU)."""
    from pbrl.envs.torchrl_env import make_env

    env = make_env(
        {
            "task": "fleenav",
            "resolution": 32,
            "max_steps": 2,
            "house": {"preset": "small"},
            "reward_weights": {"mode": "none"},
        }
    )
    yield env
    env.close()
