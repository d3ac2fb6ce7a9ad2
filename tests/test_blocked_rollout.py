"""Blocked streams (issue 16): block i of whole episodes from SeedSequence([seed, i]), rolled out
on any number of workers and any backend, give the same file; with ideal sensors a blocked bullet
stream is the blocked grid stream of the same seed."""

import json

import numpy as np
import pytest

from sim.bullet.rollout import bullet_obstacle_protocol
from sim.rollout import (
    block_seed,
    block_sizes,
    merge_blocks,
    obstacle_protocol,
    pathfinding_protocol,
)
from wheelchair_ppr.cli import main


def rollout(tmp_path, name, *args):
    out = tmp_path / f"{name}.json"
    assert main(["rollout", "--out", str(out), *args]) == 0
    return out.read_bytes()


def test_block_sizes_are_whole_blocks_then_the_rest():
    assert block_sizes(100, 30) == [30, 30, 30, 10]
    assert block_sizes(60, 30) == [30, 30] and block_sizes(5, 30) == [5]
    with pytest.raises(ValueError):
        block_sizes(10, 0)


def test_a_blocked_stream_is_its_blocks_one_after_another():
    """Episode boundaries as in one stream (blocks hold whole episodes); block i is the protocol
    run from SeedSequence([seed, i]); counts add up."""
    parts = [obstacle_protocol(n, block_seed(7, i), episode_length=4) for i, n in enumerate(block_sizes(90, 40))]
    merged = merge_blocks(parts, 10)
    assert [len(e) for e in merged.data.episodes] == [4] * 22 + [2]
    assert merged.data.meta["steps"] == 90 and merged.data.meta["blocks"]["count"] == 3
    np.testing.assert_array_equal(merged.data.episodes[10], parts[1].data.episodes[0])
    assert len(merged.states) == len(merged.distributions) == 23
    assert all(len(s) == len(e) + 1 for s, e in zip(merged.states, merged.data.episodes))
    # the blocks are different streams: block 1 does not repeat block 0
    assert not np.array_equal(parts[0].data.episodes[0:10], parts[1].data.episodes[0:10])


def test_blocked_bullet_rollout_does_not_depend_on_the_worker_count(tmp_path):
    args = ["--sim", "bullet", "--task", "obstacle", "--steps", "90", "--seed", "3", "--noise", "realistic",
            "--block-episodes", "10"]
    one = rollout(tmp_path, "w1", *args, "--workers", "1")
    assert rollout(tmp_path, "w2", *args, "--workers", "2") == one
    meta = json.loads(one)["meta"]
    assert meta["steps"] == 90 and meta["blocks"] == {"count": 3, "episodes": 10, "seeds": "SeedSequence([seed, block])"}
    assert meta["noise"] == "realistic" and meta["sim_time"] > 0
    # ideal sensors: the blocked bullet stream is the blocked grid stream of the same seed
    ideal = json.loads(rollout(tmp_path, "ideal", *args[:-4], "--block-episodes", "10", "--workers", "2"))
    grid = json.loads(rollout(tmp_path, "grid", "--task", "obstacle", "--steps", "90", "--seed", "3",
                              "--block-episodes", "10"))
    assert ideal["episodes"] == grid["episodes"] and ideal["meta"]["states"] == grid["meta"]["states"]


def test_blocked_bullet_rollout_on_ray_is_the_same_file(tmp_path, ray_cluster):
    args = ["--sim", "bullet", "--task", "obstacle", "--steps", "60", "--seed", "11", "--noise", "realistic",
            "--block-episodes", "5"]
    assert rollout(tmp_path, "ray", *args, "--workers", "2", "--backend", "ray") == rollout(tmp_path, "local", *args)


def test_blocked_pathfinding_is_traversals_from_their_own_seeds(tmp_path):
    one = json.loads(rollout(tmp_path, "p1", "--task", "pathfinding", "--repetitions", "3", "--seed", "2",
                             "--workers", "1"))
    two = json.loads(rollout(tmp_path, "p2", "--task", "pathfinding", "--repetitions", "3", "--seed", "2",
                             "--workers", "2"))
    assert one == two and one["meta"]["repetitions"] == 3 and len(one["meta"]["segments"]) == 15
    second = pathfinding_protocol(1, block_seed(2, 1))
    assert one["episodes"][5:10] == [e.tolist() for e in second.data.episodes]


def test_unblocked_stream_unchanged_without_workers(tmp_path):
    """Without --workers / --block-episodes the stream is the one long stream of the seed."""
    data = json.loads(rollout(tmp_path, "plain", "--sim", "bullet", "--task", "obstacle", "--steps", "30", "--seed", "4"))
    assert "blocks" not in data["meta"]
    assert data["episodes"] == [e.tolist() for e in bullet_obstacle_protocol(30, 4).data.episodes]


def test_address_needs_the_ray_backend(tmp_path, capsys):
    assert main(["rollout", "--task", "obstacle", "--steps", "9", "--address", "127.0.0.1:1",
                 "--out", str(tmp_path / "x.json")]) == 2
    assert "--address is for --backend ray" in capsys.readouterr().err


@pytest.mark.parametrize("address, says", [("127.0.0.1:1", "Connection refused"), ("ray://127.0.0.1:1", "Connection refused")])
def test_an_unreachable_ray_address_is_refused_before_any_work(tmp_path, capsys, address, says):
    """ray.init retries an address nobody answers at for minutes; the port is tried first."""
    out = tmp_path / "x.json"
    assert main(["rollout", "--task", "obstacle", "--steps", "9", "--workers", "2", "--backend", "ray",
                 "--address", address, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"cannot reach the Ray head at {address}" in err and says in err and not out.exists()
