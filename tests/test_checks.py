"""pursuit_env.checks: each check names the argument and the allowed range, and refuses bools as numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pursuit_env import checks


def test_integer_bounds_and_types():
    assert checks.integer("n", np.int64(3), low=1) == 3
    with pytest.raises(ValueError, match=r"n must be an integer >= 1, got 0"):
        checks.integer("n", 0, low=1)
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, 4\], got 5"):
        checks.integer("n", 5, low=1, high=4)
    for bad in (True, 2.0, "2", None):
        with pytest.raises(ValueError, match=r"n must be an integer >= 1, got"):
            checks.integer("n", bad, low=1)


def test_number_bounds_open_and_closed():
    assert checks.number("x", 0, low=0) == 0.0
    with pytest.raises(ValueError, match=r"x must be > 0, got 0.0"):
        checks.number("x", 0, low=0, low_open=True)
    with pytest.raises(ValueError, match=r"x must be in \[0, 1\), got 1.0"):
        checks.number("x", 1, low=0, high=1, high_open=True)
    assert checks.number("x", 1, low=0, high=1) == 1.0
    with pytest.raises(ValueError, match=r"x must be finite"):
        checks.number("x", math.inf)
    with pytest.raises(ValueError, match=r"x must be a number, got False"):
        checks.number("x", False)


def test_flag_choice_sequence():
    assert checks.flag("f", np.bool_(True)) is True
    with pytest.raises(ValueError, match=r"f must be true or false, got 1"):
        checks.flag("f", 1)
    assert checks.choice("mode", "a", ("a", "b")) == "a"
    with pytest.raises(ValueError, match=r"mode must be one of \['a', 'b'\], got 'c'"):
        checks.choice("mode", "c", ("a", "b"))
    with pytest.raises(ValueError, match=r"mode must be one of"):
        checks.choice("mode", ["a"], ("a", "b"))
    assert checks.sequence("s", (1, 2)) == [1, 2]
    with pytest.raises(ValueError, match=r"s must be a list, got 'ab'"):
        checks.sequence("s", "ab")


def test_points_and_matrices():
    assert checks.point("p", [1, 2]).tolist() == [1.0, 2.0]
    assert checks.points("ps", [[1, 2], [3, 4]], single=False).shape == (2, 2)
    assert checks.points("ps", [1, 2]).shape == (2,)
    with pytest.raises(ValueError, match=r"p must have shape \(2,\), got \(3,\)"):
        checks.point("p", [1, 2, 3])
    with pytest.raises(ValueError, match=r"ps must have shape \(n, 2\), got \(2,\)"):
        checks.points("ps", [1, 2], single=False)
    with pytest.raises(ValueError, match=r"p must be finite"):
        checks.point("p", [1, np.nan])
    with pytest.raises(ValueError, match=r"p must be numeric points"):
        checks.point("p", ["a", {}])
    assert checks.matrix("M", np.eye(2), (2, 2)).shape == (2, 2)
    with pytest.raises(ValueError, match=r"M must have shape \(2, 2\), got \(3, 3\)"):
        checks.matrix("M", np.eye(3), (2, 2))
