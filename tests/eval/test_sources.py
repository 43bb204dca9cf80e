"""Source arguments (:mod:`pslam.eval.sources`): integer ranges and ``gen:N`` seeds, the one parser
each for every command and the sweep specs."""
import pytest

from pslam.eval.sources import expand_sources, generator_seed, int_range


def test_int_range():
    assert int_range("3-5") == [3, 4, 5]
    assert int_range("7") == [7]
    with pytest.raises(ValueError, match="B < A"):
        int_range("5-3")
    for bad in ("a-3", "1-", "1-2-3", "-1-2"):
        with pytest.raises(ValueError, match="not an integer"):
            int_range(bad)


def test_generator_seed():
    assert generator_seed("gen:12") == 12
    assert generator_seed("office") is None
    for bad in ("gen:x", "gen:-1", "gen:1-3", "gen:", "gen: 1"):
        with pytest.raises(ValueError, match="expected gen:N"):
            generator_seed(bad)


def test_expand_sources_uses_the_same_ranges():
    assert expand_sources("office, gen:2-4") == ["office", "gen:2", "gen:3", "gen:4"]
    with pytest.raises(ValueError, match=r"bad seed range 'gen:4-2': empty range \(B < A\)"):
        expand_sources("gen:4-2")
