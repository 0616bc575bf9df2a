"""Runs of True in a mask, against a sample-by-sample walk."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oma.masks import longest_run, runs


def _walk(mask, bridge):
    """Runs by walking the samples: a run goes on over at most `bridge` False samples."""
    out, start, last = [], None, None
    for i, v in enumerate(mask):
        if not v:
            continue
        if start is None:
            start = i
        elif i - last - 1 > bridge:
            out.append((start, last + 1))
            start = i
        last = i
    if start is not None:
        out.append((start, last + 1))
    return out


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), max_size=60), st.integers(0, 4))
def test_runs_match_a_walk_over_the_samples(mask, bridge):
    starts, stops = runs(np.array(mask, dtype=bool), bridge=bridge)
    assert list(zip(starts.tolist(), stops.tolist())) == _walk(mask, bridge)


def test_longest_run_and_errors():
    m = np.array([1, 1, 0, 1, 1, 1, 0, 0, 1, 1, 1], dtype=bool)
    assert longest_run(m) == (3, 6)  # the first of the two longest
    assert runs(m, bridge=2)[0].tolist() == [0] and runs(m, bridge=2)[1].tolist() == [11]
    with pytest.raises(ValueError, match="no True"):
        longest_run(np.zeros(5, dtype=bool))
    with pytest.raises(ValueError, match="1-D"):
        runs(np.ones((2, 2), dtype=bool))
