"""CVAT "CVAT for images 1.1" XML (one file for many images) -> :class:`~lanebench.frame.Frame`.

The export (``annotations.xml`` in CVAT's zip) looks like::

    <annotations>
      <version>1.1</version>
      <meta>...</meta>
      <image id="0" name="road/0001.jpg" subset="train" width="1280" height="720">
        <polyline label="lane" source="manual" occluded="0" points="612.5,710.0;640.2,420.7" z_order="0">
          <attribute name="type">dashed</attribute>
        </polyline>
        <box label="car" .../>
      </image>
      ...
    </annotations>

Reading rules:

* ``--root`` is the folder the image ``name``\\ s are relative to (the ``images/`` folder of a CVAT export with
  images); the XML is ``ROOT/annotations.xml`` unless ``list_path`` names another file;
* each ``<image>`` is a frame, in file order: ``name`` -> ``image_path``, ``height`` / ``width`` ->
  ``image_size`` (any size), ``subset`` -> ``attrs["split"]`` (``split=NAME`` keeps only the images of that
  subset), ``id`` -> ``attrs["cvat_id"]``;
* each ``<polyline>`` is a lane, and so is a ``<polygon>`` (read as the polyline of its points, not closed); the
  points ``"x,y;x,y;..."`` are kept in the order drawn, a single point included.  Lane attributes: ``label``,
  ``shape`` (``polyline`` or ``polygon``), ``index`` (position among the image's shapes), ``occluded``,
  ``z_order``, ``group_id`` when present, and ``attributes`` (the ``<attribute name=...>`` children).  Other
  shapes (``box``, ``points``, ``ellipse``, ``mask``, ``cuboid``, ``skeleton``, ``tag``) are counted in
  ``attrs["dropped"]``;
* a ``<track>`` element means a "CVAT for video" export: an error saying to export "CVAT for images 1.1";
* errors (:class:`~lanebench.errors.LaneFormatError`) name the file and the line of the element.

Safe parsing: the XML is read with the standard library's expat parser with **no document type declaration
allowed** (a ``<!DOCTYPE`` or ``<!ENTITY`` is refused at its line), so no entity is ever expanded, internal or
external (no "billion laughs", no file or network access through entities); CVAT's exports have none.

Examples
--------
>>> xml = ('<annotations><image id="3" name="a.jpg" width="640" height="480">'
...        '<polyline label="lane" occluded="0" points="10,470;60.5,300" z_order="0"/></image></annotations>')
>>> [f] = parse_xml(xml)
>>> f.image_path, f.image_size, f.lanes[0].tolist(), f.lane_attrs[0]["label"]
('a.jpg', (480, 640), [[10.0, 470.0], [60.5, 300.0]], 'lane')
>>> parse_xml('<!DOCTYPE x [<!ENTITY a "b">]><annotations/>', path="bad.xml")
Traceback (most recent call last):
...
lanebench.errors.LaneFormatError: bad.xml:1: a document type declaration (<!DOCTYPE>) is not allowed: ...
"""

from __future__ import annotations

import math
import os
import posixpath
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from xml.parsers import expat

from lanebench.errors import LaneFormatError, OnError, SkipLog, handle
from lanebench.frame import Frame

__all__ = ["DATASET", "LANE_SHAPES", "OTHER_SHAPES", "SPLITS", "VERSION", "parse_points", "parse_xml",
           "read_dataset"]

DATASET = "cvat"
#: Bumped whenever the frames this converter produces change.
VERSION = "1"
#: ``split=`` keeps the images of that ``subset``; CVAT's usual subsets (any other name is accepted too).
SPLITS: tuple[str, ...] = ("train", "val", "test")
#: ``lanebench convert`` without ``--split`` or ``--list`` reads everything.
SPLIT_OPTIONAL = True
#: Elements of an ``<image>`` read as lanes.
LANE_SHAPES: tuple[str, ...] = ("polyline", "polygon")
#: Elements of an ``<image>`` that are annotations but not lanes (counted in ``attrs["dropped"]``).
OTHER_SHAPES: tuple[str, ...] = ("box", "points", "ellipse", "mask", "cuboid", "skeleton", "tag")
DEFAULT_FILE = "annotations.xml"


def parse_points(text: str) -> list[list[float]]:
    """CVAT's ``"x,y;x,y"`` point list as ``[[x, y], ...]`` (ValueError for anything else).

    >>> parse_points("1,2;3.5,-4")
    [[1.0, 2.0], [3.5, -4.0]]
    >>> parse_points("1,2;3")
    Traceback (most recent call last):
    ...
    ValueError: point 2 is '3', expected 'x,y'
    """
    out = []
    for k, item in enumerate(text.strip().split(";"), start=1):
        parts = item.split(",")
        if len(parts) != 2:
            raise ValueError(f"point {k} is {item!r}, expected 'x,y'")
        try:
            x, y = float(parts[0]), float(parts[1])
        except ValueError:
            raise ValueError(f"point {k} is {item!r}, expected 'x,y' numbers") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"point {k} is {item!r}: coordinates must be finite")
        out.append([x, y])
    return out


def _positive_int(attrs: dict[str, str], key: str, path: str, line: int) -> int:
    value = attrs.get(key)
    try:
        n = int(value) if value is not None else 0
    except ValueError:
        n = 0
    if n <= 0:
        raise LaneFormatError(path, line, f"<image> {key}={value!r}: expected a positive integer",
                              kind=f"bad image {key}")
    return n


class _Builder:
    """expat callbacks that build frames (a stack of open elements, frames handed out as they close)."""

    def __init__(self, parser: Any, path: str, split: str | None) -> None:
        self.p = parser
        self.path = path
        self.split = split
        self.stack: list[str] = []
        self.frames: list[Frame] = []
        self.errors: list[LaneFormatError] = []
        self.image: dict[str, Any] | None = None
        self.shape: dict[str, Any] | None = None
        self.attr_name: str | None = None
        self.attr_text: list[str] = []

    def _line(self) -> int:
        return int(self.p.CurrentLineNumber)

    def start(self, name: str, attrs: dict[str, str]) -> None:
        line = self._line()
        parent = self.stack[-1] if self.stack else None
        self.stack.append(name)
        if name == "track":
            raise LaneFormatError(self.path, line, "a <track> element: this is a 'CVAT for video' export; export "
                                                   "the task as 'CVAT for images 1.1'", kind="CVAT for video")
        if name == "image" and parent == "annotations":
            self.image = {"attrs": attrs, "line": line, "lanes": [], "lane_attrs": [], "dropped": Counter(),
                          "shapes": 0, "error": None}
            if "name" not in attrs:
                self.image["error"] = LaneFormatError(self.path, line, "<image> has no name attribute",
                                                      kind="image without name")
            return
        if self.image is None or parent != "image":
            if name == "attribute" and self.shape is not None and parent in LANE_SHAPES:
                self.attr_name = attrs.get("name", "")
                self.attr_text = []
            return
        index = self.image["shapes"]
        self.image["shapes"] += 1
        if name in LANE_SHAPES:
            try:
                pts = parse_points(attrs.get("points", ""))
            except ValueError as exc:
                if self.image["error"] is None:
                    self.image["error"] = LaneFormatError(self.path, line, f"<{name}> points: {exc}",
                                                          kind=f"bad <{name}> points")
                pts = []
            la: dict[str, Any] = {"label": attrs.get("label"), "shape": name, "index": index}
            for key in ("occluded", "z_order", "group_id"):
                if key in attrs:
                    value = attrs[key]
                    la[key] = int(value) if value.lstrip("-").isdigit() else value
            self.shape = {"points": pts, "attrs": la}
        elif name in OTHER_SHAPES:
            self.image["dropped"][f"cvat <{name}>"] += 1

    def text(self, data: str) -> None:
        if self.attr_name is not None:
            self.attr_text.append(data)

    def end(self, name: str) -> None:
        self.stack.pop()
        if name == "attribute" and self.attr_name is not None and self.shape is not None:
            self.shape["attrs"].setdefault("attributes", {})[self.attr_name] = "".join(self.attr_text).strip()
            self.attr_name = None
        elif name in LANE_SHAPES and self.shape is not None and self.stack and self.stack[-1] == "image":
            self.image["lanes"].append(self.shape["points"])
            self.image["lane_attrs"].append(self.shape["attrs"])
            self.shape = None
        elif name == "image" and self.image is not None and self.stack == ["annotations"]:
            self._close_image()
            self.image = None

    def _close_image(self) -> None:
        img = self.image
        a, line = img["attrs"], img["line"]
        subset = a.get("subset") or None
        if self.split is not None and subset != self.split:
            return
        try:
            if img["error"] is not None:
                raise img["error"]
            size = (_positive_int(a, "height", self.path, line), _positive_int(a, "width", self.path, line))
            image = posixpath.normpath(a["name"].replace("\\", "/"))
            if image.startswith(("../", "/")) or image == "..":
                raise LaneFormatError(self.path, line, f"image name {a['name']!r} must be relative to the root",
                                      kind="image name outside the root")
            attrs: dict[str, Any] = {"label_file": posixpath.basename(self.path.replace("\\", "/"))}
            if "id" in a:
                attrs["cvat_id"] = int(a["id"]) if a["id"].isdigit() else a["id"]
            if subset is not None:
                attrs["split"] = subset
            if img["dropped"]:
                attrs["dropped"] = dict(img["dropped"])
            try:
                frame = Frame(image, size, img["lanes"], img["lane_attrs"], attrs)
            except ValueError as exc:
                raise LaneFormatError(self.path, line, str(exc)) from exc
            self.frames.append(frame)
        except LaneFormatError as exc:
            self.errors.append(exc)


def _refuse_doctype(path: str, parser: Any) -> Any:
    def handler(*_: Any) -> None:
        raise LaneFormatError(path, int(parser.CurrentLineNumber),
                              "a document type declaration (<!DOCTYPE>) is not allowed: CVAT exports have none, "
                              "and entities are not expanded", kind="DOCTYPE in CVAT XML")
    return handler


def _iter_xml(chunks: Iterator[bytes | str], *, path: str, split: str | None, on_error: OnError,
              log: SkipLog | None) -> Iterator[Frame]:
    parser = expat.ParserCreate()
    refuse = _refuse_doctype(path, parser)
    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    b = _Builder(parser, path, split)
    parser.StartElementHandler = b.start
    parser.EndElementHandler = b.end
    parser.CharacterDataHandler = b.text
    parser.buffer_text = True

    def drain() -> Iterator[Frame]:
        frames, errors = b.frames, b.errors
        b.frames, b.errors = [], []
        # frames and errors keep file order between them only roughly (per chunk); errors are rare
        for err in errors:
            handle(err, on_error, log)
        yield from frames

    try:
        for chunk in chunks:
            parser.Parse(chunk, False)
            yield from drain()
        parser.Parse(b"", True)
    except expat.ExpatError as exc:
        raise LaneFormatError(path, exc.lineno, f"invalid XML: {expat.ErrorString(exc.code)} at column "
                                                f"{exc.offset + 1}", kind="invalid XML") from None
    except LookupError as exc:  # <?xml encoding="..."?> names no codec Python knows: expat's handler raises it
        raise LaneFormatError(path, parser.CurrentLineNumber, f"invalid XML: {exc}"[:200],
                              kind="invalid XML") from None
    yield from drain()


def parse_xml(text: str | bytes, *, path: str = "<xml>", split: str | None = None, on_error: OnError = "raise",
              log: SkipLog | None = None) -> list[Frame]:
    """The frames of a CVAT-for-images XML document given as text (pure)."""
    return list(_iter_xml(iter([text]), path=path, split=split, on_error=on_error, log=log))


def read_dataset(
    root: str | os.PathLike[str],
    *,
    list_path: str | os.PathLike[str] | None = None,
    split: str | None = None,
    on_error: OnError = "raise",
    log: SkipLog | None = None,
) -> Iterator[Frame]:
    """Stream the frames of a CVAT-for-images XML file (``ROOT/annotations.xml`` or ``list_path``).

    ``split`` keeps only the images whose ``subset`` is that name.  The file is parsed in 1 MiB chunks, so a
    large export is never held in memory whole.
    """
    root = Path(root)
    path = Path(list_path) if list_path is not None else root / DEFAULT_FILE
    if not path.is_absolute() and list_path is not None:
        path = root / path
    if not path.is_file():
        raise FileNotFoundError(f"CVAT annotation file {path} not found (give --list FILE.xml)")

    def chunks() -> Iterator[bytes]:
        with open(path, "rb") as fh:
            while True:
                data = fh.read(1 << 20)
                if not data:
                    return
                yield data

    yield from _iter_xml(chunks(), path=str(path), split=split, on_error=on_error, log=log)
