"""Reading an image as ``cv2.imread(path, cv2.IMREAD_COLOR)`` gives it, JPEG files through a faster decoder.

LaneAF's data loaders read every frame with ``cv2.imread``, so the training cache and the dataset must get its
pixels.  :func:`read_color` returns exactly that array (uint8 H x W x 3, BGR; ``None`` where cv2 cannot decode the
file).  A plain JPEG goes to simplejpeg instead: the same libjpeg-turbo decoder with the same settings (accurate
integer IDCT, smooth chroma upsampling, grey replicated to three channels), but without ``cv2.imread``'s fresh
pages at every call (~1,400 page faults per CULane frame): 3.1 ms against 7.5 ms per 1640 x 590 frame here.
It is taken only where it gives cv2's pixels:

* the installed cv2 decodes JPEG with libjpeg-turbo (its build information says so) and simplejpeg decodes a
  set of probe images (every chroma subsampling cv2 writes, baseline and progressive, colour and grey) to
  cv2's pixels, checked once per process (:func:`_decoders_agree`);
* the file is an 8-bit baseline, extended or progressive Huffman JPEG with one or three components (no CMYK,
  no 12-bit, no arithmetic coding or lossless) whose EXIF orientation, if it has one, is 1: ``cv2.imread``
  turns images whose orientation is 2-8, simplejpeg does not;
* the image is within cv2's size limits (``OPENCV_IO_MAX_IMAGE_WIDTH`` / ``_HEIGHT`` / ``_PIXELS``): cv2.imread
  refuses a larger one, simplejpeg would decode it;
* simplejpeg raises nothing (a corrupt or truncated file, which libjpeg reports as a warning, goes to cv2,
  which decodes what it can).

Everything else is ``cv2.imread`` itself.
"""

from __future__ import annotations

import functools
import os

import cv2
import numpy as np

__all__ = ["read_color"]

_SOI = b"\xff\xd8"
_FAST_SOF = {0xC0, 0xC1, 0xC2}  # baseline, extended sequential and progressive Huffman coding
_OTHER_SOF = {0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
_STANDALONE = {0x01, *range(0xD0, 0xD8)}  # TEM and RSTn carry no length


def read_color(path: str | os.PathLike[str]) -> np.ndarray | None:
    """``cv2.imread(path, cv2.IMREAD_COLOR)``'s array: uint8 (H, W, 3) BGR, or ``None`` where cv2 cannot decode
    the file (an empty file included).  OSError (a missing or unreadable file) is raised.

    Examples
    --------
    >>> import tempfile
    >>> d = tempfile.mkdtemp(); p = os.path.join(d, "a.jpg")
    >>> img = np.zeros((4, 6, 3), np.uint8); img[..., 2] = 200
    >>> _ = cv2.imwrite(p, img)
    >>> np.array_equal(read_color(p), cv2.imread(p, cv2.IMREAD_COLOR))
    True
    """
    with open(path, "rb") as fh:
        data = fh.read(2)
        if data == _SOI and _decoders_agree():  # (where they do not, cv2 reads every file: not read twice)
            data += fh.read()
    size = _plain_jpeg(data)
    if size is not None and _cv2_allows(*size):
        try:
            return _decode(data)
        except ValueError:
            pass  # corrupt or truncated: cv2.imread decodes what it can
    # cv2.imread itself, not cv2.imdecode of the bytes: the two differ on a truncated JPEG (imread returns the
    # rows it could decode, imdecode None)
    return cv2.imread(os.fspath(path), cv2.IMREAD_COLOR)


def _decode(data: bytes) -> np.ndarray:
    """simplejpeg's BGR decode with libjpeg's default settings, cv2's: accurate integer IDCT, smooth upsampling;
    ValueError for anything libjpeg warns about."""
    import simplejpeg

    return simplejpeg.decode_jpeg(data, colorspace="BGR", fastdct=False, fastupsample=False, strict=True)


def _cv2_allows(height: int, width: int) -> bool:
    """Whether cv2 decodes an image of this size at all: cv2.imread refuses one over its limits (1 << 20 rows or
    columns, 1 << 30 pixels, or the OPENCV_IO_MAX_IMAGE_* variables), which simplejpeg would decode."""
    try:
        limits = [int(os.environ.get(f"OPENCV_IO_MAX_IMAGE_{k}", d)) for k, d in
                  (("WIDTH", 1 << 20), ("HEIGHT", 1 << 20), ("PIXELS", 1 << 30))]
    except ValueError:
        return False  # a setting cv2 would read its own way: cv2 decides
    return width <= limits[0] and height <= limits[1] and width * height <= limits[2]


def _plain_jpeg(data: bytes) -> tuple[int, int] | None:
    """``(height, width)`` of an 8-bit Huffman-coded JPEG with 1 or 3 components, a size in its frame header and
    no EXIF orientation other than 1, read from its markers up to the first scan; ``None`` for anything else or
    anything unexpected in them (the file goes to cv2)."""
    if not data.startswith(_SOI):
        return None
    pos, n, size = 2, len(data), None
    while pos + 4 <= n:
        if data[pos] != 0xFF:
            return None
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
            continue
        if marker in _STANDALONE:
            pos += 2
            continue
        length = int.from_bytes(data[pos + 2:pos + 4], "big")
        body = data[pos + 4:pos + 2 + length]
        if length < 2 or len(body) != length - 2:
            return None
        if marker in _OTHER_SOF or (marker in _FAST_SOF and size is not None):
            return None
        if marker in _FAST_SOF:
            if len(body) < 6 or body[0] != 8 or body[5] not in (1, 3):
                return None
            size = (int.from_bytes(body[1:3], "big"), int.from_bytes(body[3:5], "big"))
            if not size[0] or not size[1]:  # a height set later by a DNL marker
                return None
        elif marker == 0xE1 and body.startswith(b"Exif\x00\x00") and _orientation(body[6:]) != 1:
            return None
        elif marker == 0xDA:  # start of scan: the header is complete
            return size
        pos += 2 + length
    return None


def _orientation(tiff: bytes) -> int | None:
    """The orientation tag (0x0112) of an EXIF block's first IFD: 1 where it has none, ``None`` where the block
    cannot be read (the file then goes to cv2)."""
    if len(tiff) < 8 or tiff[:2] not in (b"II", b"MM"):
        return None
    order = "little" if tiff[:2] == b"II" else "big"
    ifd = int.from_bytes(tiff[4:8], order)
    if ifd + 2 > len(tiff):
        return None
    count = int.from_bytes(tiff[ifd:ifd + 2], order)
    if ifd + 2 + 12 * count > len(tiff):
        return None
    for i in range(count):
        entry = tiff[ifd + 2 + 12 * i:ifd + 14 + 12 * i]
        if int.from_bytes(entry[:2], order) == 0x0112:
            kind = int.from_bytes(entry[2:4], order)
            return int.from_bytes(entry[8:10], order) if kind == 3 else None  # SHORT, as EXIF defines it
    return 1


@functools.lru_cache(maxsize=1)
def _decoders_agree() -> bool:
    """Whether simplejpeg is installed and gives cv2's pixels here: cv2's JPEG codec must be libjpeg-turbo, and
    both must decode probe images (5 chroma subsamplings x baseline/progressive x colour/grey, odd sizes, cv2's
    encoder) alike.  Once per process, ~4 ms."""
    try:
        import simplejpeg  # noqa: F401
    except ImportError:
        return False
    jpeg = [line for line in cv2.getBuildInformation().splitlines() if line.strip().startswith("JPEG:")]
    if not jpeg or "libjpeg-turbo" not in jpeg[0]:
        return False
    # a textured colour image of an odd size (no numpy.random: importing it would double the probe's time)
    yy, xx = np.mgrid[0:37, 0:53]
    colour = np.dstack([(7 * xx + 3 * yy) % 256, (2 * xx + 11 * yy + 60) % 256, (9 * (xx ^ yy)) % 256])
    colour = np.ascontiguousarray(colour, dtype=np.uint8)
    names = [f"IMWRITE_JPEG_SAMPLING_FACTOR_{s}" for s in ("411", "420", "422", "440", "444")]
    if not all(hasattr(cv2, name) for name in names):
        return False
    samplings = [getattr(cv2, name) for name in names]
    for sampling in samplings:
        for progressive in (0, 1):
            for img in (colour, colour[..., 1]):
                ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90, cv2.IMWRITE_JPEG_PROGRESSIVE,
                                                     progressive, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, sampling])
                if not ok:
                    return False
                try:
                    want = cv2.imdecode(buf, cv2.IMREAD_COLOR)
                    got = _decode(buf.tobytes())
                except (cv2.error, ValueError):  # e.g. OPENCV_IO_MAX_IMAGE_PIXELS below the probe's size
                    return False
                if want is None or got.shape != want.shape or not np.array_equal(got, want):
                    return False
    return True
