"""Image sizes for CurveLanes without decoding images: JPEG (and PNG) headers, or a ``{name: [w, h]}`` file.

CurveLanes images come in three sizes (2560 x 1440 for most, 1570 x 660 and 1280 x 720 for the rest), and both
de-facto evaluators need each image's size (LaneMetricCore rescales to 224 x 224 by it; UFLDv2's converter scales
to 2560 x 1440 by it).  Reading a size costs one header: :func:`jpeg_size` walks the JPEG markers up to the first
start-of-frame (SOF) segment and reads its height and width fields; nothing is decoded.

Examples
--------
>>> import io
>>> header = bytes.fromhex("ffd8ffe000104a46494600010100000100010000ffc0000b080294062201011100")
>>> jpeg_size_of(io.BytesIO(header))
(1570, 660)
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import BinaryIO

from lanebench.errors import LaneFormatError
from lanebench.textio import read_text

__all__ = ["SizeLookup", "image_size", "jpeg_size", "jpeg_size_of", "png_size_of", "read_image_sizes",
           "write_image_sizes"]

# Start-of-frame markers (baseline, extended, progressive, lossless, arithmetic ...): C0..CF except DHT (C4),
# JPG (C8) and DAC (CC), which are not frames.
_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
# Markers without a length field: TEM, RST0..7, SOI.
_STANDALONE = frozenset([0x01, *range(0xD0, 0xD9)])
_PNG = b"\x89PNG\r\n\x1a\n"


def _read(fh: BinaryIO, n: int, path: str) -> bytes:
    data = fh.read(n)
    if len(data) != n:
        raise LaneFormatError(path, None, "truncated image header: no frame size found before the end of the file",
                              kind="truncated image header")
    return data


def jpeg_size_of(fh: BinaryIO, *, path: str = "<jpeg>") -> tuple[int, int]:
    """``(width, height)`` from the SOF segment of the JPEG stream ``fh`` (read from its start).

    Raises :class:`~lanebench.errors.LaneFormatError` naming ``path`` when the stream is not a JPEG, ends before
    a SOF segment or has a zero size.
    """
    if _read(fh, 2, path) != b"\xff\xd8":
        raise LaneFormatError(path, None, "not a JPEG file (no SOI marker)", kind="not a JPEG file")
    while True:
        byte = _read(fh, 1, path)[0]
        if byte != 0xFF:
            raise LaneFormatError(path, None, f"corrupt JPEG header: expected a marker, found byte 0x{byte:02x}",
                                  kind="corrupt JPEG header")
        marker = _read(fh, 1, path)[0]
        while marker == 0xFF:  # fill bytes before a marker
            marker = _read(fh, 1, path)[0]
        if marker in _STANDALONE:
            continue
        if marker == 0xD9:
            break
        length = int.from_bytes(_read(fh, 2, path), "big")
        if length < 2:
            raise LaneFormatError(path, None, f"corrupt JPEG header: segment length {length}",
                                  kind="corrupt JPEG header")
        if marker in _SOF:
            seg = _read(fh, 5, path)  # precision, height, width
            height = int.from_bytes(seg[1:3], "big")
            width = int.from_bytes(seg[3:5], "big")
            if width == 0 or height == 0:
                raise LaneFormatError(path, None, f"JPEG frame size {width}x{height} (a zero height is not "
                                      "supported)", kind="zero JPEG size")
            return width, height
        fh.seek(length - 2, os.SEEK_CUR)
    raise LaneFormatError(path, None, "JPEG ends without a frame (SOF) segment", kind="no JPEG frame")


def png_size_of(fh: BinaryIO, *, path: str = "<png>") -> tuple[int, int]:
    """``(width, height)`` from the IHDR chunk of a PNG stream (read from its start); a zero size is refused, as
    :func:`jpeg_size_of` refuses one."""
    head = _read(fh, 24, path)
    if head[:8] != _PNG or head[12:16] != b"IHDR":
        raise LaneFormatError(path, None, "not a PNG file", kind="not a PNG file")
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    if width == 0 or height == 0:
        raise LaneFormatError(path, None, f"PNG image size {width}x{height} (a zero size is not supported)",
                              kind="zero PNG size")
    return width, height


def jpeg_size(path: str | os.PathLike[str]) -> tuple[int, int]:
    """``(width, height)`` of an image file from its header (JPEG; PNG is accepted too).  Nothing is decoded."""
    with open(path, "rb") as fh:
        magic = fh.read(2)
        fh.seek(0)
        if magic == _PNG[:2]:
            return png_size_of(fh, path=str(path))
        return jpeg_size_of(fh, path=str(path))


def read_image_sizes(path: str | os.PathLike[str]) -> dict[str, tuple[int, int]]:
    """A ``{name: [width, height]}`` JSON file (names are image stems, as in ``valid/images/<name>.jpg``)."""
    spath = str(path)
    try:
        doc = json.loads(read_text(path))
    except json.JSONDecodeError as exc:
        raise LaneFormatError(spath, exc.lineno, f"not valid JSON: {exc.msg}") from None
    except RecursionError:
        raise LaneFormatError(spath, None, "JSON nested too deeply", kind="JSON nested too deep") from None
    if not isinstance(doc, dict):
        raise LaneFormatError(spath, None, "expected an object {name: [width, height]}")
    out: dict[str, tuple[int, int]] = {}
    for name, wh in doc.items():
        if (not isinstance(wh, list) or len(wh) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in wh)):
            raise LaneFormatError(spath, None, f"size of {name!r} must be [width, height] (positive integers), "
                                  f"got {wh!r}", kind="bad image size")
        out[str(name)] = (wh[0], wh[1])
    return out


def write_image_sizes(sizes: Mapping[str, tuple[int, int]], path: str | os.PathLike[str]) -> None:
    """Write ``{name: [width, height]}`` (sorted by name) as :func:`read_image_sizes` reads it."""
    from lanebench.outputs import open_output  # atomic, never through a link, 'disk full' named

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open_output(path, "w", encoding="utf-8", newline="\n") as fh:
        json.dump({k: [int(w), int(h)] for k, (w, h) in sorted(sizes.items())}, fh, indent=0, sort_keys=True)


def image_size(name: str, image_file: Path, sizes: Mapping[str, tuple[int, int]] | None,
               *, listed_at: str = "") -> tuple[int, int]:
    """``(width, height)`` of one image: from ``sizes[name]`` when a mapping is given, else from the file's header.

    A name missing from ``sizes`` or an image file that does not exist raises ``LaneFormatError`` (``listed_at``
    says where the image was listed).
    """
    if sizes is not None:
        try:
            return sizes[name]
        except KeyError:
            raise LaneFormatError(str(image_file), None, f"no size for {name!r} in the image-size file{listed_at}",
                                  kind="image size unknown") from None
    try:
        return jpeg_size(image_file)
    except FileNotFoundError:
        raise LaneFormatError(str(image_file), None, f"image not found, so its size is unknown{listed_at}; give "
                              "the sizes with --image-sizes FILE ({name: [width, height]})",
                              kind="image not found") from None


class SizeLookup:
    """Each listed image's ``(width, height)``: from ``sizes`` when given, else from the image's header, else --
    the image absent -- from ``fallback_file`` (the root's ``image_sizes.json``), read once, on first need."""

    def __init__(self, sizes: Mapping[str, tuple[int, int]] | None, fallback_file: Path) -> None:
        self.sizes = sizes
        self.fallback_file = fallback_file
        self._fallback: Mapping[str, tuple[int, int]] | None = None

    def __call__(self, name: str, image_file: Path, *, listed_at: str = "") -> tuple[int, int]:
        if self.sizes is None and not image_file.exists() and self.fallback_file.is_file():
            if self._fallback is None:
                self._fallback = read_image_sizes(self.fallback_file)
            return image_size(name, image_file, self._fallback, listed_at=listed_at)
        return image_size(name, image_file, self.sizes, listed_at=listed_at)
