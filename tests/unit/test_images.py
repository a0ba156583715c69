"""sar_msgs_py.images: decoding every common encoding, central crop and the area resize (no ROS)."""

from __future__ import annotations

import io
from fractions import Fraction

import numpy as np
import pytest
from PIL import Image as PilImage

from sar_msgs_py.images import (
    ENCODINGS,
    ImageDecodeError,
    area_resize,
    central_crop,
    decode,
    decode_compressed,
    decode_fitted,
    fit,
)


def _scene(height: int = 39, width: int = 52, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, size=(height, width, 3), dtype=np.uint8)


def _pattern_640x480() -> np.ndarray:
    """R = x // 3, G = y // 2, B = a 16-pixel checkerboard (255 where the square indices add up odd)."""
    y, x = np.mgrid[0:480, 0:640]
    return np.stack((x // 3, y // 2, 255 * ((x // 16 + y // 16) % 2)), axis=2).astype(np.uint8)


# --- the area resize against hand-computed means ----------------------------------------------
def test_640x480_to_52x39_gives_the_hand_computed_means() -> None:
    out = area_resize(_pattern_640x480(), 39, 52)
    assert out.shape == (39, 52, 3) and out.dtype == np.uint8
    # Each output pixel covers 160/13 = 12.31 input pixels per side (480/39 = 640/52).
    # Pixel (0, 0), x and y in [0, 160/13): R = x // 3 over x = 0..11 whole and 4/13 of x = 12:
    # (3 * (0 + 1 + 2 + 3) + 4 * 4/13) / (160/13) = 250/160 = 1.5625 -> 2.
    # G = y // 2 over y = 0..11 whole and 4/13 of y = 12: (2 * 15 + 6 * 4/13) / (160/13) = 2.5875 -> 3.
    # B: the whole pixel lies in checker square (0, 0), which is black.
    assert tuple(out[0, 0]) == (2, 3, 0)
    # Pixel (1, 1), x and y in [160/13, 320/13): R over 9/13 of x = 12 (4), 13..23 whole, 8/13 of
    # x = 24 (8): (36/13 + 8 + 15 + 18 + 21 + 64/13) / (160/13) = 906/160 = 5.6625 -> 6.
    # G over 9/13 of y = 12 (6), 13..23 whole (6, 7, 7, ..., 11, 11: 96), 8/13 of y = 24 (12):
    # (54/13 + 96 + 96/13) / (160/13) = 1398/160 = 8.7375 -> 9.
    # B: the squares split at 16, so 48/13 of each side lies in square 0 and 112/13 in square 1;
    # the odd squares cover 2 * 48 * 112 of 160^2: 0.42 * 255 = 107.1 -> 107.
    assert tuple(out[1, 1]) == (6, 9, 107)
    # Pixel (38, 51), x in [7840/13, 640) and y in [5880/13, 480): R over 4/13 of x = 627 (209),
    # then 628..639 whole (209 x2, 210 x3, 211 x3, 212 x3, 213: 2530):
    # (836/13 + 2530) / (160/13) = 33726/160 = 210.79 -> 211.
    assert out[38, 51, 0] == 211


def test_area_resize_matches_exact_fractional_weights_for_many_sizes() -> None:
    def reference(image: np.ndarray, height: int, width: int) -> np.ndarray:
        def weights(n_in: int, n_out: int) -> np.ndarray:
            matrix = np.zeros((n_out, n_in))
            for k in range(n_out):
                low, high = Fraction(k * n_in, n_out), Fraction((k + 1) * n_in, n_out)
                for i in range(n_in):
                    overlap = min(high, i + 1) - max(low, i)
                    if overlap > 0:
                        matrix[k, i] = float(overlap / Fraction(n_in, n_out))
            return matrix
        wy, wx = weights(image.shape[0], height), weights(image.shape[1], width)
        return np.einsum("ki,ijc,lj->klc", wy, image.astype(float), wx, optimize=True)

    for in_h, in_w, h, w in [(120, 160, 39, 52), (480, 640, 39, 52), (7, 5, 3, 4), (10, 10, 13, 7), (39, 52, 78, 104)]:
        image = _scene(in_h, in_w, seed=in_h)
        out = area_resize(image, h, w).astype(float)
        assert np.abs(out - reference(image, h, w)).max() <= 0.5 + 1e-9, (in_h, in_w, h, w)


def test_a_frame_at_the_target_size_is_returned_unchanged_as_a_copy() -> None:
    scene = _scene()
    out = fit(scene, 39, 52)
    np.testing.assert_array_equal(out, scene)
    assert not np.shares_memory(out, scene)


def test_integer_factors_average_blocks_and_replicate_pixels() -> None:
    scene = _scene(8, 12)
    blocks = scene.reshape(4, 2, 6, 2, 3).astype(float).mean(axis=(1, 3))
    np.testing.assert_array_equal(area_resize(scene, 4, 6), np.floor(blocks + 0.5).astype(np.uint8))
    np.testing.assert_array_equal(area_resize(scene, 16, 24), scene.repeat(2, axis=0).repeat(2, axis=1))


def test_a_uniform_frame_stays_uniform_at_any_size() -> None:
    flat = np.full((480, 640, 3), (200, 17, 93), np.uint8)
    assert (fit(flat, 39, 52) == (200, 17, 93)).all()


# --- central crop ------------------------------------------------------------------------------
def test_a_wider_camera_keeps_the_middle_of_its_view() -> None:
    wide = np.zeros((720, 1280, 3), np.uint8)
    wide[:, 160:1120] = 255  # exactly the central 4:3 part
    cropped = central_crop(wide, 52 / 39)
    assert cropped.shape == (720, 960, 3) and (cropped == 255).all()
    assert (fit(wide, 39, 52) == 255).all()


def test_a_taller_camera_keeps_the_middle_rows_and_a_matching_aspect_is_not_cropped() -> None:
    assert central_crop(np.zeros((600, 400, 3), np.uint8), 4 / 3).shape == (300, 400, 3)
    assert central_crop(np.zeros((480, 640, 3), np.uint8), 52 / 39).shape == (480, 640, 3)


# --- encodings ---------------------------------------------------------------------------------
def _encode(scene: np.ndarray, encoding: str, padding: int = 0) -> tuple[int, bytes]:
    """Raw bytes of ``scene`` in ``encoding`` with ``padding`` bytes after every row; (step, data)."""
    if encoding in ("rgb8", "bgr8", "rgba8", "bgra8"):
        pixels = scene[:, :, ::-1] if encoding.startswith("bgr") else scene
        if encoding.endswith("a8"):
            pixels = np.concatenate((pixels, np.full(scene.shape[:2] + (1,), 255, np.uint8)), axis=2)
    elif encoding == "mono8":
        pixels = scene[:, :, :1]
    else:
        pixels = _to_yuv422(scene, encoding)
    rows = pixels.reshape(scene.shape[0], -1)
    rows = np.concatenate((rows, np.full((rows.shape[0], padding), 7, np.uint8)), axis=1)
    return rows.shape[1], rows.tobytes()


def _to_yuv422(scene: np.ndarray, encoding: str) -> np.ndarray:
    """BT.601 limited range, chroma from the left pixel of each pair (the scene repeats it)."""
    rgb = scene.astype(float)
    y = 16 + 0.257 * rgb[..., 0] + 0.504 * rgb[..., 1] + 0.098 * rgb[..., 2]
    u = 128 - 0.148 * rgb[..., 0] - 0.291 * rgb[..., 1] + 0.439 * rgb[..., 2]
    v = 128 + 0.439 * rgb[..., 0] - 0.368 * rgb[..., 1] - 0.071 * rgb[..., 2]
    y, u, v = (np.clip(np.rint(c), 0, 255).astype(np.uint8) for c in (y, u, v))
    y0, y1, u0, v0 = y[:, 0::2], y[:, 1::2], u[:, 0::2], v[:, 0::2]
    order = (u0, y0, v0, y1) if encoding == "yuv422" else (y0, u0, y1, v0)
    return np.stack(order, axis=2)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
@pytest.mark.parametrize("padding", [0, 5])
def test_every_packed_colour_encoding_gives_the_same_rgb(encoding: str, padding: int) -> None:
    scene = _scene()
    step, data = _encode(scene, encoding, padding)
    out = decode(encoding, 39, 52, step, data)
    np.testing.assert_array_equal(out, scene)
    assert out.flags.writeable and out.flags.c_contiguous


def test_mono8_is_replicated_to_three_channels() -> None:
    grey = np.repeat(_scene()[:, :, :1], 3, axis=2)
    step, data = _encode(grey, "mono8", padding=3)
    np.testing.assert_array_equal(decode("mono8", 39, 52, step, data), grey)


@pytest.mark.parametrize("encoding", ["yuv422", "yuv422_yuy2"])
def test_yuv422_gives_the_scene_within_rounding(encoding: str) -> None:
    scene = np.repeat(_scene(39, 26), 2, axis=1)  # pixel pairs share a colour: 4:2:2 loses nothing else
    step, data = _encode(scene, encoding, padding=4)
    out = decode(encoding, 39, 52, step, data).astype(int)
    # 8-bit Y'CbCr steps are coarser than RGB's: a round trip is within a few levels.
    assert np.abs(out - scene).max() <= 3
    assert np.abs(out - scene).mean() < 1.0
    # The same scene through rgb8 and through YUV gives the same network input within rounding.
    assert np.abs(fit(out.astype(np.uint8), 13, 13).astype(int) - fit(scene, 13, 13)).max() <= 3


def test_every_advertised_encoding_decodes() -> None:
    scene = np.repeat(np.repeat(_scene(4, 3)[:, :, :1], 3, axis=2), 2, axis=1)  # grey pairs
    for encoding in ENCODINGS:
        step, data = _encode(scene, encoding)
        assert decode(encoding, 4, 6, step, data).shape == (4, 6, 3), encoding


@pytest.mark.parametrize("encoding, height, width, step, size, message", [
    ("rgb8", 2, 3, 9, 17, "expected step\\*height = 18"),
    ("rgb8", 0, 3, 9, 0, "no pixels"),
    ("rgb8", 2, 3, 8, 18, "step 8 is shorter than a row of 9"),
    ("bayer_rggb8", 2, 3, 3, 6, "unsupported image encoding 'bayer_rggb8'"),
    ("yuv422", 2, 3, 6, 12, "even width"),
    ("16UC1", 2, 3, 6, 12, "unsupported"),
])
def test_malformed_frames_are_refused_with_the_reason(encoding: str, height: int, width: int, step: int,
                                                      size: int, message: str) -> None:
    with pytest.raises(ImageDecodeError, match=message):
        decode(encoding, height, width, step, bytes(size))


def test_longer_data_than_needed_is_accepted() -> None:
    scene = _scene(2, 3)
    assert (decode("rgb8", 2, 3, 9, scene.tobytes() + b"\x00" * 4) == scene).all()


# --- compressed frames -------------------------------------------------------------------------
def _compressed(scene: np.ndarray, fmt: str) -> bytes:
    buffer = io.BytesIO()
    PilImage.fromarray(scene).save(buffer, format=fmt, **({"quality": 95} if fmt == "JPEG" else {}))
    return buffer.getvalue()


def test_png_is_lossless_and_jpeg_is_close() -> None:
    scene = _scene(40, 52)
    np.testing.assert_array_equal(decode_compressed(_compressed(scene, "PNG")), scene)
    smooth = _pattern_640x480()[::4, ::4].copy()
    smooth[:, :, 2] = 90  # JPEG is made for smooth photographs, not for noise or sharp checkers
    jpeg = decode_compressed(_compressed(smooth, "JPEG")).astype(int)
    assert jpeg.shape == smooth.shape and np.abs(jpeg - smooth).mean() < 3


def test_a_broken_compressed_frame_is_refused() -> None:
    with pytest.raises(ImageDecodeError, match="cannot be decoded"):
        decode_compressed(b"\xff\xd8 not really a jpeg")


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_decode_fitted_is_fit_of_decode(encoding: str) -> None:
    scene = np.repeat(_scene(48, 32), 2, axis=1)  # 64 wide, pairs share a colour
    if encoding == "mono8":
        scene = np.repeat(scene[:, :, :1], 3, axis=2)
    step, data = _encode(scene, encoding, padding=6)
    np.testing.assert_array_equal(decode_fitted(encoding, 48, 64, step, data, 13, 17),
                                  fit(decode(encoding, 48, 64, step, data), 13, 17))
