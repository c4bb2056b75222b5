"""The channel table is the one declaration of a channel: its codec and its status board name."""

from __future__ import annotations

import dataclasses

import pytest

import lcmtypes
from botlab import codec
from botlab.channels import CHANNELS, Channel, status_channels
from botlab.codec import REGISTRY, channel_codec, mirror_declared
from botlab.messages import ExplorationProgress
from server.wire.protocol import STATUS_FIELDS, StatusFrame


def test_a_row_naming_its_dataclass_gets_the_mirror_codec() -> None:
    """A type with no codec of its own (here: one taken out of the registry) is mirrored from
    the dataclass its row names, and round-trips."""
    held = REGISTRY.pop("exploration_progress_t")
    try:
        row = Channel(
            "X_PROGRESS", "exploration_progress_t", "1 Hz", "x →", "x", ExplorationProgress
        )
        mirror_declared([row])
        made = REGISTRY["exploration_progress_t"]
        assert made is not held and made.py_type is ExplorationProgress
        assert made.lcm_type is lcmtypes.exploration_progress_t
        value = ExplorationProgress(
            known_free_m2=12.5, frontiers=3, goal_distance_m=1.5, goal_travel_m=2.0, t=4.0
        )
        assert made.decode(made.encode(value)) == value
        assert made.encode(value) == held.encode(value)  # the same wire as the codec it replaced
    finally:
        REGISTRY["exploration_progress_t"] = held


def test_a_declared_dataclass_is_the_codec_s() -> None:
    for row in CHANNELS:
        if row.message is not None:
            assert channel_codec(row.name).py_type is row.message, row.name


def test_status_names_are_unique_and_each_is_a_field_of_the_status_frame() -> None:
    names = [c.status for c in status_channels()]
    assert len(names) == len(set(names)) == 7
    fields = {f.name: f for f in dataclasses.fields(StatusFrame)}
    for row in status_channels():
        assert STATUS_FIELDS[row.name] == row.status and row.status in fields
        assert fields[row.status].default is None
    with pytest.raises(AssertionError):  # a typed read that asks for the wrong dataclass
        StatusFrame(slam=codec.SLAM_STATUS.py_type(1)).latest("SLAM_STATUS", ExplorationProgress)
