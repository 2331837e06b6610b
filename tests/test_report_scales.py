"""The report's figures take their return axis from the data: the rovers' [0, 1], or any other
scale as it is (returns of 1-5, negative returns), never clipped to [0, 1]."""

from __future__ import annotations

import numpy as np
import pytest

from options_rl.zoo.reporting.figures import return_axis


def test_returns_in_zero_one_keep_the_rovers_axis():
    assert return_axis([0.0, 0.3, 1.0]) == (-0.02, 1.02)
    assert return_axis([]) == (-0.02, 1.02)


@pytest.mark.parametrize("values", [[1.0, 2.5, 5.0], [-30.0, -4.0], [0.2, 1.7], [3.0, 3.0]])
def test_other_scales_get_an_axis_that_holds_every_value(values):
    low, high = return_axis(np.array(values + [np.nan]))
    assert low < min(values) and high > max(values)
    assert high - low < 2 * (max(values) - min(values)) + 1.0  # a margin, not a [0, 1]-anchored range
