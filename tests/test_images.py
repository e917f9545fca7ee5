"""lanebench.images.read_color: cv2.imread(IMREAD_COLOR)'s pixels, JPEG through simplejpeg where that is the same."""

from __future__ import annotations

import os
import struct

import cv2
import numpy as np
import pytest

from lanebench import images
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


@pytest.fixture
def decoded(monkeypatch):
    """Counts the files read_color gives simplejpeg; skips where the two decoders do not agree here (a cv2 without
    libjpeg-turbo: every file is cv2's, which the tests below would not exercise)."""
    if not _decoders_agree():
        pytest.skip("cv2 and simplejpeg do not decode alike here: read_color takes cv2.imread for every file")
    calls = []
    decode = images._decode

    def spy(data):
        calls.append(len(data))
        return decode(data)

    monkeypatch.setattr(images, "_decode", spy)
    return calls


@pytest.mark.parametrize("shape", [(590, 1640, 3), (37, 53, 3), (9, 17, 3), (1, 1, 3), (37, 53)])
@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("quality, progressive, restart", [(95, 0, 0), (50, 1, 0), (100, 0, 3), (75, 1, 2)])
def test_jpeg_pixels_are_cv2_imreads(tmp_path, decoded, shape, sampling, quality, progressive, restart):
    data = _jpeg(_image(shape), quality, sampling, progressive, restart)
    path = tmp_path / "a.jpg"
    path.write_bytes(data)
    assert _plain_jpeg(data) == shape[:2]
    got, want = read_color(path), cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert decoded == [len(data)]  # simplejpeg decoded it
    assert got.dtype == np.uint8 and got.shape == want.shape
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("order", ["II", "MM"])
@pytest.mark.parametrize("orientation", [1, 3, 6, 8])
def test_exif_orientation_is_applied_as_cv2_imread_does(tmp_path, decoded, orientation, order):
    """cv2.imread turns an image whose EXIF orientation is 2-8; such files go to cv2, orientation 1 stays fast."""
    data = _with_exif(_jpeg(_image((20, 30, 3))), orientation, order)
    path = tmp_path / "e.jpg"
    path.write_bytes(data)
    want = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert want.shape[:2] == ((30, 20) if orientation in (6, 8) else (20, 30))
    np.testing.assert_array_equal(read_color(path), want)
    assert len(decoded) == (orientation == 1)


def test_without_agreeing_decoders_every_file_is_cv2s(tmp_path, decoded, monkeypatch):
    monkeypatch.setattr(images, "_decoders_agree", lambda: False)
    path = tmp_path / "a.jpg"
    path.write_bytes(_jpeg(_image((37, 53, 3))))
    np.testing.assert_array_equal(read_color(path), cv2.imread(str(path), cv2.IMREAD_COLOR))
    assert decoded == []


def test_cv2s_size_limits_send_the_file_to_cv2(tmp_path):
    """cv2.imread refuses an image over OPENCV_IO_MAX_IMAGE_PIXELS (read when cv2 starts): so does read_color,
    where simplejpeg would decode it.  In a fresh process with the limit set."""
    import subprocess
    import sys
    import textwrap

    path = tmp_path / "a.jpg"
    path.write_bytes(_jpeg(_image((60, 80, 3))))
    code = textwrap.dedent(f"""
        import cv2
        from lanebench.images import read_color
        def outcome(f):
            try:
                r = f()
            except Exception as exc:
                return type(exc).__name__
            return None if r is None else r.shape
        print(outcome(lambda: cv2.imread({str(path)!r}, cv2.IMREAD_COLOR)), outcome(lambda: read_color({str(path)!r})))
        """)
    env = {**os.environ, "OPENCV_IO_MAX_IMAGE_PIXELS": "2500"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.split()[-2:] == ["error", "error"], out  # cv2.imread raises cv2.error, and so does read_color
    assert images._cv2_allows(60, 80) and not images._cv2_allows(1 << 16, 1 << 15)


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


@pytest.mark.parametrize("setting", ["fastdct", "fastupsample"])
def test_the_probe_tells_a_decoder_that_differs(monkeypatch, setting):
    """The probe images have the detail to show libjpeg's fast IDCT or fast upsampling (what another decoder
    build could differ by): with either, the decoders do not agree and every file is cv2's."""
    simplejpeg = pytest.importorskip("simplejpeg")
    monkeypatch.setattr(images, "_decode", lambda data: simplejpeg.decode_jpeg(data, colorspace="BGR", strict=True,
                                                                                **{setting: True}))
    assert images._decoders_agree.__wrapped__() is False
