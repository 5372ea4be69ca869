"""The package's shared helpers against the loops they replace."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from demosift.data.demonstrations import concat_ranges
from demosift.data.metadata import to_jsonable


@given(st.lists(st.tuples(st.integers(0, 50), st.integers(0, 8)), max_size=12))
def test_concat_ranges_equals_the_loop(ranges):
    starts = [a for a, _ in ranges]
    stops = [a + n for a, n in ranges]
    loop = [np.arange(a, b) for a, b in zip(starts, stops)]
    expected = np.concatenate(loop) if loop else np.zeros(0, np.int64)
    got = concat_ranges(starts, stops)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, expected)


def test_to_jsonable_covers_every_former_copy():
    class Thing:
        def __repr__(self):
            return "Thing()"

    value = {
        1: np.float32(0.5),
        "a": (np.int64(3), b"bytes"),
        "arr": np.array([b"x", b"y"]),
        "obj": Thing(),
    }
    assert to_jsonable(value, default=repr) == {
        "1": 0.5,
        "a": [3, "bytes"],
        "arr": ["x", "y"],
        "obj": "Thing()",
    }
    assert to_jsonable(value)["obj"].__class__ is Thing  # without default: left as is
