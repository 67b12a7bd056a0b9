"""pr2_perception.perception.cloud: packed colours, RGB -> HSV, the (N,4) layout (pure numpy: no ROS needed)."""
import colorsys

import numpy as np
import pytest

from pr2_perception.perception.cloud import drop_nan_points, make_points, pack_rgb, rgb_to_hsv, unpack_rgb


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


# --- packed colours ---

def test_pack_unpack_round_trip_random_colours():
    rng = np.random.default_rng(8)
    colors = rng.integers(0, 256, size=(20_000, 3), dtype=np.uint8)
    colors[:4] = [(0, 0, 0), (255, 255, 255), (255, 0, 0), (0, 0, 255)]
    packed = pack_rgb(colors)
    assert packed.dtype == np.float32 and packed.shape == (20_000,)
    bits = _bits(packed)
    expected = (colors[:, 0].astype(np.uint32) << 16) | (colors[:, 1].astype(np.uint32) << 8) | colors[:, 2]
    np.testing.assert_array_equal(bits, expected)
    out = unpack_rgb(packed)
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, colors)


def test_unpack_nan_is_black():
    packed = np.array([np.nan, pack_rgb([[1, 2, 3]])[0]], dtype=np.float32)
    np.testing.assert_array_equal(unpack_rgb(packed), [[0, 0, 0], [1, 2, 3]])


# --- HSV ---

def _special_colours():
    greys = [(v, v, v) for v in (0, 1, 64, 127, 128, 254, 255)]
    primaries = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0), (0, 255, 255), (255, 0, 255),
                 (128, 0, 0), (0, 1, 0), (255, 0, 1), (255, 1, 0), (1, 0, 255)]  # hue wrap-around neighbours
    return np.array(greys + primaries, dtype=np.uint8)


def _hue_distance(a, b):
    d = np.abs(a - b) % 1.0
    return np.minimum(d, 1.0 - d)  # hue is circular: 0 and 1 are the same hue


@pytest.mark.parametrize("as_float", [False, True])
def test_rgb_to_hsv_matches_colorsys(as_float):
    rng = np.random.default_rng(9)
    colors = np.vstack([_special_colours(), rng.integers(0, 256, size=(5000, 3), dtype=np.uint8)])
    hsv = rgb_to_hsv(colors.astype(np.float64) if as_float else colors)
    assert hsv.shape == (len(colors), 3) and hsv.dtype == np.float64
    assert (hsv >= 0).all() and (hsv <= 1).all()
    expected = np.array([colorsys.rgb_to_hsv(*(c / 255.0)) for c in colors.astype(np.float64)])
    np.testing.assert_allclose(hsv[:, 1:], expected[:, 1:], rtol=0, atol=1e-9)
    assert _hue_distance(hsv[:, 0], expected[:, 0]).max() <= 1e-9


def test_rgb_to_hsv_known_values():
    hsv = rgb_to_hsv(np.array([(0, 0, 0), (255, 255, 255), (255, 0, 0), (0, 255, 0), (0, 0, 255), (128, 128, 128)],
                              dtype=np.uint8))
    np.testing.assert_allclose(hsv, [[0, 0, 0], [0, 0, 1], [0, 1, 1], [1 / 3, 1, 1], [2 / 3, 1, 1],
                                     [0, 0, 128 / 255]], atol=1e-12)


def test_make_points_and_drop_nan_points():
    pts = make_points([[0, 0, 0], [np.nan, 1, 1], [1, np.inf, 1], [1, 2, 3]], [[1, 2, 3]] * 4)
    assert pts.dtype == np.float32 and pts.shape == (4, 4)
    np.testing.assert_array_equal(unpack_rgb(pts[:, 3]), [[1, 2, 3]] * 4)
    kept = drop_nan_points(pts)
    np.testing.assert_array_equal(kept[:, :3], [[0, 0, 0], [1, 2, 3]])
    assert np.isnan(make_points([[0, 0, 0]])[:, 3]).all()  # no colours: colour unknown
