"""Fixtures of the learner's tests: synthetic hover frames, and one model trained once per session."""

from __future__ import annotations

import pytest
import torch

from workers import synthetic

# The CI and development machines have two cores shared with other test runs.
torch.set_num_threads(2)


@pytest.fixture(scope="session")
def hover():
    """(frame, object mask): the synthetic table with the object at the frame centre."""
    return synthetic.hover_frame(seed=0)
