"""engine.harmonic_fill: the unknown pixels take the harmonic interpolant of the known ones."""

from __future__ import annotations

import numpy as np
import pytest

from engine.harmonic_fill import harmonic_fill


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_a_linear_ramp_is_filled_exactly_and_the_known_pixels_are_kept(dtype) -> None:
    """A linear function is harmonic: unknown pixels away from the border (where a pixel has
    fewer than four neighbours) come back exactly, wherever and however many they are."""
    rng = np.random.default_rng(3)
    yy, xx = np.mgrid[0:40, 0:50]
    ramp = (0.3 * yy - 0.7 * xx + 5.0).astype(dtype)
    unknown = np.zeros(ramp.shape, bool)
    unknown[1:-1, 1:-1] = rng.random((38, 48)) < 0.2
    unknown[10:20, 15:30] = True  # and a wide hole
    scrambled = np.where(unknown, rng.normal(0, 100, ramp.shape), ramp).astype(dtype)
    out = harmonic_fill(scrambled, ~unknown)
    assert out.dtype == dtype
    np.testing.assert_array_equal(out[~unknown], ramp[~unknown])
    np.testing.assert_allclose(out[unknown], ramp[unknown], rtol=1e-5, atol=1e-4)


def test_an_unknown_pixel_is_the_mean_of_its_neighbours_and_the_edge_cases_hold() -> None:
    image = np.zeros((5, 5))
    image[1, 2], image[3, 2], image[2, 1], image[2, 3] = 1.0, 2.0, 3.0, 6.0
    known = np.ones((5, 5), bool)
    known[2, 2] = False
    assert harmonic_fill(image, known)[2, 2] == pytest.approx(3.0)
    np.testing.assert_array_equal(harmonic_fill(image, np.ones((5, 5), bool)), image)
    np.testing.assert_array_equal(harmonic_fill(image + 1, np.zeros((5, 5), bool)), 0.0)
