"""Hand-computed quantities on the tiny house (see tiny_house.py) against the env.

Grid: 0.05 m cells; walls cover col 0 / col 79 / row 0 / row 59; a cell is reachable when its centre
is more than 0.18 m from every wall cell centre, so reachable cols are 4..75 and rows 4..55.
Start (1.025, 1.525), facing east. The goal region of the ball = reachable cells within 1 m of its
footprint (x >= 2.48 on the start row): the first is the cell centred at x = 2.525, so the geodesic
distance from the start is 2.525 - 1.025 = 1.5 m = six MoveAheads.
"""

import numpy as np
import pytest
import torch

from pbrl.envs.tasks.navigation import DONE, LOOK_DOWN, LOOK_UP, MOVE_AHEAD

START = (1.025, 1.525)


@pytest.fixture(scope="module")
def env(tiny_house):
    import gymnasium as gym

    import pbrl.envs  # noqa: F401

    e = gym.make("PBRL-ObjectNav-v0", houses=[tiny_house], obs_mode="rgb", house_preset="procthor").unwrapped
    yield e
    e.close()


def reset(env, **opts):
    options = {"goal_category": "BasketBall", "start_position": START, "start_heading": 0, **opts}
    return env.reset(seed=0, options=options)


def test_grid_by_hand(tiny_house):
    g = tiny_house.grid
    rows, cols = np.nonzero(g.reachable)
    assert cols.min() == 4 and rows.min() == 4 and rows.max() == 55
    # the ball covers cols 70..73, rows 28..31; 0.18 m clearance keeps the agent 4 cells away
    assert not g.reachable[30, 67] and g.reachable[30, 66]
    assert g.occupancy[28:32, 70:74].all() and not g.occupancy[27, 70] and not g.occupancy[28, 74]


def test_episode_by_hand(env):
    obs, info = reset(env)
    assert env.target_categories[int(obs["goal"][0])] == "BasketBall"
    assert env.shortest_path[0].item() == pytest.approx(1.5, abs=1e-5)
    subs = []
    # 1) LookDown: the pose does not move. Safety window at (1.025, 1.525): x columns -0.475, -0.225
    #    and 0.025 and y rows 0.025 and 3.025 (of 0.025 .. 3.025) fall on unreachable cells or
    #    outside: reachable = (13 - 3) * (13 - 2) = 110, unreachable = 59 > 55 -> -0.005 * 59.
    _, _, term, trunc, info = env.step(LOOK_DOWN)
    s = info["sub_rewards"][0]
    assert s[0].item() == pytest.approx(-0.01)
    assert s[1].item() == 0 and s[2].item() == 0 and s[3].item() == 0
    assert s[4].item() == pytest.approx(-0.005 * 59)
    assert env.unreachable_in_window()[0].item() == 59
    env.step(LOOK_UP)
    # 2) six MoveAheads to x = 2.525: path efficiency 0.25 each (1.5 in all), one new 0.25 m cell each
    #    (0.6), the ball becomes visible within 1 m at the last one: 4.0 * 1/1.
    for _ in range(6):
        _, _, term, trunc, info = env.step(MOVE_AHEAD)
        subs.append(info["sub_rewards"][0].clone())
        assert not term.any() and not trunc.any()
    subs = torch.stack(subs)
    assert env.pos[0, 0].item() == pytest.approx(2.525, abs=1e-5)
    assert subs[:, 1].sum().item() == pytest.approx(1.5, abs=1e-4)
    assert subs[:, 1].numpy() == pytest.approx([0.25] * 6, abs=1e-4)
    assert subs[:, 2].numpy() == pytest.approx([0.1] * 6)
    assert subs[:, 3].numpy() == pytest.approx([0, 0, 0, 0, 0, 4.0])
    # safety after the first move (x = 1.275): 2 x-columns and 2 y-rows off -> 169 - 11 * 11 = 48,
    # under the threshold of 55, so 0; from x = 1.525 on the ball is within 2 m, so the term is off.
    assert subs[:, 4].abs().sum().item() == 0
    # 3) Done with the ball visible within 1 m: success, +10, SPL = 1.5 / max(1.5, 1.5) = 1
    _, reward, term, trunc, info = env.step(DONE)
    assert term.all() and info["success"].all()
    assert info["task_reward"][0].item() == 10.0
    assert info["spl"][0].item() == pytest.approx(1.0, abs=1e-4)
    assert info["distance_to_goal"][0].item() == pytest.approx(0.0)
    assert info["episode_length"][0].item() == 9
    assert info["collisions"][0].item() == 0


def test_failed_done_and_spl_of_detour(env):
    reset(env)
    _, _, term, _, info = env.step(DONE)  # at the start, 2.455 m from the ball
    assert term.all() and not info["success"].any() and info["spl"][0].item() == 0
    assert info["task_reward"][0].item() == 0.0
    assert info["distance_to_goal"][0].item() == pytest.approx(1.5, abs=1e-5)


def test_blocked_move_counts_collision(env):
    reset(env, start_position=(0.275, 1.525), start_heading=6)  # facing west, 0.225 m from the wall face
    before = env.pos.clone()
    _, _, _, _, info = env.step(MOVE_AHEAD)
    assert torch.equal(env.pos, before)
    assert info["collided"].all() and info["collisions"][0].item() == 1
    assert info["path_length"][0].item() == 0


def test_truncation_at_T(tiny_house):
    import gymnasium as gym

    e = gym.make("PBRL-ObjectNav-v0", houses=[tiny_house], max_steps=5).unwrapped
    reset(e)
    for k in range(5):
        _, _, term, trunc, info = e.step(LOOK_DOWN if k % 2 == 0 else LOOK_UP)
    assert trunc.all() and not term.any() and info["episode_length"][0].item() == 5
    with pytest.raises(RuntimeError, match="reset"):
        e.step(MOVE_AHEAD)
    e.close()


@pytest.mark.parametrize("bad", [6, -1, 2.5, [0, 1]])
def test_bad_action(env, bad):
    reset(env)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


def test_goal_bearing_by_hand(tiny_house):
    """``objectives.goal_bearing``: the state's last four task entries locate the ball from the camera.
    At the start (1.025, 1.525), facing east, horizon 30° down: the ball's centre (3.6, 1.5, 0.12) lies
    2.5751 m ahead, 0.025 m to the right (agent frame (0.99995, -0.00971)); the camera (0.87 m) looks
    at it atan2(0.75, 2.5751) = 16.24° down, 13.76° above the horizon: (16.24 - 30) / 60 = -0.2293;
    its footprint (x from 3.48) is 2.455 m away."""
    import gymnasium as gym

    import pbrl.envs  # noqa: F401

    e = gym.make(
        "PBRL-ObjectNav-v0",
        houses=[tiny_house],
        obs_mode="state",
        house_preset="procthor",
        objectives={"goal_bearing": True},
    ).unwrapped
    try:
        obs, _ = reset(e)
        rules = e.rules
        assert obs["state"].shape[-1] == e.state_dim() == 6 + rules.STATE_TASK_DIM + 4 + 4 * 13 * 13 + 1
        bearing = obs["state"][0, 6 + rules.STATE_TASK_DIM : 6 + rules.STATE_TASK_DIM + 4]
        assert bearing.numpy() == pytest.approx([0.99995, -0.00971, -0.2293, 0.2455], abs=2e-4)
        # turning left by 30° turns the bearing right by 30° in the agent's frame; looking down 30°
        # puts the ball 16.24 - 60 = -43.76° from the horizon
        from pbrl.envs.tasks.navigation import ROTATE_LEFT

        obs, *_ = e.step(ROTATE_LEFT)
        obs, *_ = e.step(LOOK_DOWN)
        b = obs["state"][0, 6 + rules.STATE_TASK_DIM : 6 + rules.STATE_TASK_DIM + 4]
        angle = np.degrees(np.arctan2(b[1].item(), b[0].item()))
        assert angle == pytest.approx(-30.56, abs=0.05) and b[2].item() == pytest.approx((16.24 - 60) / 60, abs=2e-4)
    finally:
        e.close()


def test_state_ends_with_the_blocked_flag(tiny_house):
    """The state's last entry is 1 right after a MoveAhead that did not move (every other entry is
    then what it was), 0 after any other step and at a reset."""
    import gymnasium as gym

    import pbrl.envs  # noqa: F401
    from pbrl.envs.tasks.navigation import ROTATE_LEFT

    e = gym.make("PBRL-ObjectNav-v0", houses=[tiny_house], obs_mode="state", house_preset="procthor").unwrapped
    obs, _ = reset(e, start_position=(0.275, 1.525), start_heading=6)  # facing west, at the wall
    assert obs["state"][0, -1].item() == 0.0
    blocked, *_ = e.step(MOVE_AHEAD)
    assert blocked["state"][0, -1].item() == 1.0
    assert torch.equal(blocked["state"][0, :5], obs["state"][0, :5])  # same pose: only the flag tells
    turned, *_ = e.step(ROTATE_LEFT)
    assert turned["state"][0, -1].item() == 0.0
    reset(e, start_position=(0.275, 1.525), start_heading=6)
    e.step(MOVE_AHEAD)  # blocked again: the flag is 1 when the next episode starts
    obs, _ = reset(e)
    assert obs["state"][0, -1].item() == 0.0
    e.close()
