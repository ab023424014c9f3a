import pytest


@pytest.fixture(scope="session")
def rollouts():
    """Two real ObjectNav episodes (untrained actor-critic, 32x32 RGB) with their houses: built once."""
    from tests.data.episodes import real_rollouts

    return real_rollouts(episodes=2, max_steps=10, resolution=32)
