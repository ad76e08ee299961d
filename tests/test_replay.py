"""The replay buffer (agents/replay.py): FIFO past its capacity, growth past its first allocation with every row
kept, and minibatches drawn only from what was stored."""

from __future__ import annotations

import numpy as np
import torch

from agents.replay import ReplayBuffer

OBS, ACT = 3, 2


def fill(buffer: ReplayBuffer, start: int, stop: int) -> None:
    """Rows ``start`` to ``stop - 1``, row i holding i in every float column and i % 10 as its head."""
    for i in range(start, stop):
        buffer.add(np.full(OBS, i), np.full(ACT, i), float(i), np.full(OBS, i), i % 2 == 1, head=i % 10)


def stored(buffer: ReplayBuffer) -> list[int]:
    """The row number each slot holds, slot by slot."""
    return [int(v) for v in buffer.obs[: len(buffer), 0]]


def test_past_its_capacity_the_oldest_rows_are_overwritten_in_order():
    buffer = ReplayBuffer(5, OBS, ACT)
    fill(buffer, 0, 5)
    assert (len(buffer), buffer.pos, stored(buffer)) == (5, 0, [0, 1, 2, 3, 4])
    fill(buffer, 5, 12)  # seven more: slots 0, 1 written twice
    assert (len(buffer), buffer.pos) == (5, 2)
    assert stored(buffer) == [10, 11, 7, 8, 9]
    for column in (buffer.action, buffer.next_obs):  # every column of a row moves with it
        assert column[:5].tolist() == [[v] * column.shape[1] for v in (10, 11, 7, 8, 9)]
    assert buffer.reward[:5, 0].tolist() == [10, 11, 7, 8, 9]
    assert buffer.done[:5, 0].tolist() == [0, 1, 1, 0, 1]
    assert buffer.head[:5].tolist() == [0, 1, 7, 8, 9]


def test_growing_past_the_first_allocation_keeps_every_row_and_stops_at_the_capacity():
    buffer = ReplayBuffer(10_000, OBS, ACT)
    first = buffer.rows.shape[0]
    assert first < 10_000  # a big buffer starts small
    fill(buffer, 0, first + 3)
    assert buffer.rows.shape[0] == 2 * first and len(buffer) == first + 3
    assert stored(buffer) == list(range(first + 3))
    assert buffer.head[: first + 3].tolist() == [i % 10 for i in range(first + 3)]
    assert np.shares_memory(buffer.obs, buffer.rows) and np.shares_memory(buffer.done, buffer.rows)  # views rebound
    fill(buffer, first + 3, 10_000)
    assert buffer.rows.shape[0] == 10_000  # capped at the capacity, not the next power of two
    fill(buffer, 10_000, 10_002)  # and it wraps there
    assert buffer.pos == 2 and stored(buffer)[:3] == [10_000, 10_001, 2]


def test_a_minibatch_holds_stored_rows_only_in_the_columns_the_update_reads():
    buffer = ReplayBuffer(10_000, OBS, ACT)
    fill(buffer, 1, 4)  # rows 1, 2, 3; the slots after them are zeros, never to be drawn
    batch = buffer.sample(2_000, np.random.default_rng(0))
    assert set(batch["obs"][:, 0].tolist()) == {1.0, 2.0, 3.0}
    assert batch["obs"].shape == (2_000, OBS) and batch["action"].shape == (2_000, ACT)
    assert batch["reward"].shape == batch["done"].shape == (2_000, 1) and batch["head"].dtype == torch.int64
    same_row = batch["obs"][:, 0]
    for name in ("action", "next_obs", "reward"):
        assert torch.equal(batch[name][:, 0], same_row), name
    assert torch.equal(batch["done"][:, 0], (same_row % 2 == 1).float())
    assert torch.equal(batch["head"], (same_row % 10).long())
