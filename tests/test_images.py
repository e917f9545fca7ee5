"""lanebench.images.read_color: cv2.imread(IMREAD_COLOR)'s pixels, JPEG through simplejpeg where that is the same."""

from __future__ import annotations

import struct

import cv2
import numpy as np
import pytest

from lanebench.images import _decoders_agree, _plain_jpeg, read_color

SAMPLINGS = ["411", "420", "422", "440", "444"]


def _image(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    img = np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)
    return cv2.GaussianBlur(img, (0, 0), 2) if min(shape[:2]) > 4 else img


def _jpeg(img: np.ndarray, quality: int = 90, sampling: str = "420", progressive: int = 0, restart: int = 0) -> bytes:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_PROGRESSIVE, progressive,
                                         cv2.IMWRITE_JPEG_RST_INTERVAL, restart, cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
                                         getattr(cv2, f"IMWRITE_JPEG_SAMPLING_FACTOR_{sampling}")])
    assert ok
    return buf.tobytes()


def _with_exif(data: bytes, orientation: int, order: str = "II") -> bytes:
    """``data`` with an EXIF APP1 segment after SOI whose first IFD holds one orientation tag."""
    o = "<" if order == "II" else ">"
    tiff = (order.encode() + struct.pack(o + "HI", 42, 8) + struct.pack(o + "H", 1)
            + struct.pack(o + "HHIH", 0x0112, 3, 1, orientation) + b"\0\0" + struct.pack(o + "I", 0))
    body = b"Exif\0\0" + tiff
    return data[:2] + b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body + data[2:]


def test_the_fast_decoder_is_taken_here():
    """The cases below exercise simplejpeg, not only the fallback: cv2 and simplejpeg agree on this machine."""
    assert _decoders_agree()


@pytest.mark.parametrize("shape", [(590, 1640, 3), (37, 53, 3), (9, 17, 3), (1, 1, 3), (37, 53)])
@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("quality, progressive, restart", [(95, 0, 0), (50, 1, 0), (100, 0, 3), (75, 1, 2)])
def test_jpeg_pixels_are_cv2_imreads(tmp_path, shape, sampling, quality, progressive, restart):
    data = _jpeg(_image(shape), quality, sampling, progressive, restart)
    path = tmp_path / "a.jpg"
    path.write_bytes(data)
    assert _plain_jpeg(data)
    got, want = read_color(path), cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert got.dtype == np.uint8 and got.shape == want.shape
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("order", ["II", "MM"])
@pytest.mark.parametrize("orientation", [1, 3, 6, 8])
def test_exif_orientation_is_applied_as_cv2_imread_does(tmp_path, orientation, order):
    """cv2.imread turns an image whose EXIF orientation is 2-8; such files go to cv2, orientation 1 stays fast."""
    data = _with_exif(_jpeg(_image((20, 30, 3))), orientation, order)
    path = tmp_path / "e.jpg"
    path.write_bytes(data)
    assert _plain_jpeg(data) is (orientation == 1)
    want = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert want.shape[:2] == ((30, 20) if orientation in (6, 8) else (20, 30))
    np.testing.assert_array_equal(read_color(path), want)


@pytest.mark.parametrize("case", ["truncated", "png", "grey-png", "16-bit-png", "empty", "garbage", "bad-marker"])
def test_other_files_are_cv2s_to_decode(tmp_path, case):
    """Files that are not plain JPEGs (or that simplejpeg refuses) give cv2.imread's result, None included."""
    img = _image((40, 60, 3))
    data = {"truncated": lambda: _jpeg(img)[:-400],
            "png": lambda: cv2.imencode(".png", img)[1].tobytes(),
            "grey-png": lambda: cv2.imencode(".png", img[..., 0])[1].tobytes(),
            "16-bit-png": lambda: cv2.imencode(".png", img.astype(np.uint16) * 257)[1].tobytes(),
            "empty": lambda: b"",
            "garbage": lambda: b"\xff\xd8\xff\xe0not a jpeg at all",
            "bad-marker": lambda: _jpeg(img)[:2] + b"\x00\x00" + _jpeg(img)[2:]}[case]()
    path = tmp_path / "x.img"
    path.write_bytes(data)
    want = cv2.imread(str(path), cv2.IMREAD_COLOR)
    got = read_color(path)
    if want is None:
        assert got is None
    else:
        np.testing.assert_array_equal(got, want)
    assert not _plain_jpeg(data) or case == "truncated"


def test_a_missing_file_raises_oserror(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_color(tmp_path / "none.jpg")
