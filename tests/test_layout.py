"""Declared vectors (ahrskit.filters.layout): offsets, named mappings and back."""

import pickle

import numpy as np
import pytest

from ahrskit.filters.layout import Layout, Slot, State, state_vector

L = Layout(Slot("q", 4, "1", "attitude"), Slot("p", 4, "rad²", "cov", shape=(2, 2)),
           Slot("t", 1, "s", "time"), Slot("flag", 1, "bool", "set"))


def test_offsets_follow_the_declaration():
    assert [L[n] for n in L.names()] == [0, 4, 8, 9] and L.size == 10
    assert L.span("p") == slice(4, 8)
    with pytest.raises(ValueError, match="twice"):
        Layout(Slot("a", 1, "1", ""), Slot("a", 2, "1", ""))
    with pytest.raises(ValueError, match="shape"):
        Layout(Slot("a", 3, "1", "", shape=(2, 2)))


def test_unpack_pack_round_trip_with_shapes_and_flags():
    v = np.arange(10.0)
    d = L.unpack(v)
    assert d["t"] == 8.0 and isinstance(d["t"], float)
    assert d["flag"]  # a flag (9.0 != 0) comes back as a bool, and packs as 1.0
    np.testing.assert_array_equal(d["p"], [[4.0, 5.0], [6.0, 7.0]])
    d["q"][0] = 99.0  # a copy: the vector is untouched
    assert v[0] == 0.0
    np.testing.assert_array_equal(L.pack(d), [99.0, 1, 2, 3, 4, 5, 6, 7, 8, 1])


def test_batch_unpack_gives_views_per_slot():
    rows = np.arange(20.0).reshape(2, 10)
    d = L.unpack(rows, copy=False)
    assert d["q"].shape == (2, 4) and d["t"].shape == (2,) and d["p"].shape == (2, 2, 2)
    assert np.shares_memory(d["q"], rows)


def test_pack_names_what_is_missing_or_unknown():
    with pytest.raises(ValueError, match=r"missing.*'p'.*unknown.*'x'"):
        L.pack({"q": [1, 0, 0, 0], "t": 0.0, "flag": 0.0, "x": 1.0})
    with pytest.raises(ValueError, match="'q' must have 4 values"):
        L.pack({"q": [1, 0], "p": np.zeros(4), "t": 0.0, "flag": 0.0})


def test_state_is_a_mapping_and_its_vector():
    v = np.linspace(0.0, 1.0, 10)
    s = State(L, v)
    assert s["t"] == pytest.approx(v[8])
    np.testing.assert_array_equal(np.asarray(s), v)
    back = pickle.loads(pickle.dumps(s))
    assert isinstance(back, State)
    np.testing.assert_array_equal(np.asarray(back), v)
    np.testing.assert_array_equal(state_vector(L, s), v)
    np.testing.assert_array_equal(state_vector(L, dict(s)), v)
    with pytest.raises(ValueError, match=r"shape \(10,\)"):
        state_vector(L, np.zeros(3))
