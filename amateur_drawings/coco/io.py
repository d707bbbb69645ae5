"""Reading and writing COCO annotation files: streamed, checked, atomic.

The reader walks the top-level object itself, reading the file in blocks. Inside the ``images`` and
``annotations`` arrays it cuts each block at a record boundary and parses it with simdjson, whose lazy records let
keypoints and polygons go into numpy columns as raw buffers, without a Python float per number. It never holds
the whole file or the whole dict in memory, which is what makes the 178k-annotation Amateur Drawings file cheap
to open (``bench/bench_coco_loading.py`` measures it against ``pycocotools.COCO``). A block simdjson rejects (for
example one with ``NaN``, which Python writes but JSON forbids) is decoded record by record with the standard
library instead, so the checks can report the bad value.
"""

from __future__ import annotations

import codecs
import itertools
import json
import os
import re
from pathlib import Path
from typing import Iterator

import simdjson

from amateur_drawings.coco.builder import DatasetBuilder
from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.coco.problems import Problem
from amateur_drawings.errors import AnnotationError
from amateur_drawings.safety.limits import MAX_JSON_FILE_BYTES
from amateur_drawings.util.fileio import atomic_path, atomic_write_json, note_input

BLOCK_CHARS = 1 << 22
_WHITESPACE = " \t\n\r"


class _BlockReader:
    """A growing text window over a file, consumed from the front by the decoder."""

    def __init__(self, handle, path: Path):
        self.handle = handle
        self.path = path
        self.decoder = codecs.getincrementaldecoder("utf-8")()
        self.buffer = ""
        self.position = 0
        self.consumed_chars = 0
        self.bytes_read = 0
        self.eof = False

    def fill(self) -> bool:
        """Read one more block; False at end of file."""
        if self.eof:
            return False
        data = self.handle.read(BLOCK_CHARS)
        pending = len(self.decoder.getstate()[0])  # bytes of a character cut by the previous read
        try:
            text = self.decoder.decode(data, final=not data)
        except UnicodeDecodeError as error:
            byte = self.bytes_read - pending + error.start  # error.start counts from this read's first byte
            raise AnnotationError(f"{self.path}: not UTF-8 text ({error.reason} near byte {byte})") from error
        self.bytes_read += len(data)
        if not data:
            # Leave the window where it is: callers still hold positions in it (for error offsets, for example).
            self.eof = True
            return False
        # Drop what has been consumed so the window stays small.
        self.consumed_chars += self.position
        self.buffer = self.buffer[self.position:] + text
        self.position = 0
        if len(self.buffer) > MAX_JSON_FILE_BYTES:  # one value (a record, a top-level key) longer than the limit
            raise self.error(f"one value runs past {MAX_JSON_FILE_BYTES:,} characters (the limit on JSON read "
                             f"whole: MAX_JSON_FILE_BYTES)")
        return True

    def skip_whitespace(self) -> None:
        while True:
            buffer, position = self.buffer, self.position
            while position < len(buffer) and buffer[position] in _WHITESPACE:
                position += 1
            self.position = position
            if position < len(buffer) or not self.fill():
                return

    def peek(self) -> str:
        self.skip_whitespace()
        if self.position >= len(self.buffer):
            raise self.error("unexpected end of file")
        return self.buffer[self.position]

    def expect(self, char: str) -> None:
        if self.peek() != char:
            raise self.error(f"expected {char!r}, found {self.buffer[self.position]!r}")
        self.position += 1

    def value(self, decoder: json.JSONDecoder):
        """Decode the next JSON value, reading more of the file when it is cut by the block boundary."""
        self.skip_whitespace()
        while True:
            try:
                value, end = decoder.raw_decode(self.buffer, self.position)
            except RecursionError:  # arrays nested thousands deep: no annotation file nests more than a few
                raise self.error("values nested too deeply") from None
            except json.JSONDecodeError as error:
                # An error well inside the window is real; one at its end may just be a cut-off value.
                near_end = error.pos + 1024 >= len(self.buffer) or error.msg.startswith("Unterminated string")
                if near_end and self.fill():
                    continue
                raise self.error(error.msg, error.pos) from error
            except ValueError as error:  # an integer of over 4,300 digits (Python's limit on int(str))
                raise self.error(str(error).split(";")[0]) from None
            # A number at the window's end may continue in the next block; "12." + "5" stops at the "." and
            # "1.5e" + "-3" at the "e", so a value ending up to 2 characters before the end is retried as well.
            if end + 2 >= len(self.buffer) and not self.eof and self.fill():
                continue
            self.position = end
            return value

    def error(self, message: str, position: int | None = None) -> AnnotationError:
        position = self.position if position is None else position
        offset = self.consumed_chars + position
        return AnnotationError(f"{self.path}: invalid JSON: {message} (at character {offset})")


def iter_sections(path: Path) -> Iterator[tuple[str, object]]:
    """Yield ``(key, value)`` for each top-level key; ``images`` and ``annotations`` values are record iterators."""
    decoder = json.JSONDecoder()
    with open(path, "rb") as handle:
        reader = _BlockReader(handle, path)
        reader.fill()
        reader.expect("{")
        if reader.peek() == "}":
            return
        while True:
            key = reader.value(decoder)
            if not isinstance(key, str):
                raise reader.error("expected a key string")
            reader.expect(":")
            if key in ("images", "annotations") and reader.peek() == "[":
                yield key, _iter_array(reader, decoder)
            else:
                yield key, reader.value(decoder)
            if reader.peek() == ",":
                reader.position += 1
                continue
            reader.expect("}")
            reader.skip_whitespace()
            if reader.position < len(reader.buffer):
                raise reader.error("unexpected data after the top-level object")
            return


#: A record boundary candidate: the end of an object followed by the next record or the end of the array.
_BOUNDARY = re.compile(r"\}\s*(?=,\s*\{|\])")
#: The same, at the end of the array only.
_ARRAY_END = re.compile(r"\}\s*(?=\])")
_MAX_CANDIDATES = 4
#: An array of at most one element. simdjson's ``as_buffer`` flattens nested arrays, so the builder's fast path
#: would take ``[1, [2], 3, 4]`` for a box; every nested array that passes its length checks holds one of these.
_SHORT_ARRAY = re.compile(r"\[[^\[\],]*\]")


def _iter_array(reader: _BlockReader, decoder: json.JSONDecoder) -> Iterator[object]:
    reader.expect("[")
    if reader.peek() == "]":
        reader.position += 1
        return
    while True:
        # Here a record starts. One that is not an object is decoded alone and left to the builder to report.
        records, slow_until = _parse_block(reader) if reader.peek() == "{" else (None, 0)
        if records is not None:
            yield from records
            records = None
        else:  # simdjson refused the block: decode it record by record, the slow and exact way
            while True:
                yield reader.value(decoder)
                if reader.peek() != "," or reader.consumed_chars + reader.position >= slow_until:
                    break
                reader.position += 1
        # After a record: a comma and the next record, or the end of the array.
        separator = reader.peek()
        if separator == "]":
            reader.position += 1
            return
        if separator != ",":
            raise reader.error(f"expected ',' or ']' after a record, found {separator!r}")
        reader.position += 1


def _parse_block(reader: _BlockReader) -> tuple[list | None, int]:
    """Parse the complete records at the front of the window with simdjson.

    Returns (records, 0), or (None, offset) when simdjson cannot: the caller then decodes up to that absolute
    character offset with the standard library.
    """
    while len(reader.buffer) - reader.position < BLOCK_CHARS and reader.fill():
        pass
    buffer, start = reader.buffer, reader.position
    cuts = [m.end() for m in _BOUNDARY.finditer(buffer, max(start, len(buffer) - (1 << 20)))]
    # The last cuts, then (as they may all lie past this array, in the next section) the first ends of an array:
    # the first of those that parses is this array's end.
    array_ends = (m.end() for m in itertools.islice(_ARRAY_END.finditer(buffer, start), _MAX_CANDIDATES))
    for end in itertools.chain(reversed(cuts[-_MAX_CANDIDATES:]), array_ends):
        try:
            document = simdjson.Parser().parse(("[" + buffer[start:end] + "]").encode("utf-8"))
        # A cut inside a record or a string, or a value simdjson rejects (NaN: ValueError; integers beyond 64 bits
        # and very deep nesting: RuntimeError).
        except (ValueError, RuntimeError):
            continue
        if _has_nested_short_array(buffer, start, end):
            return None, reader.consumed_chars + end
        reader.position = end
        return list(document), 0
    return None, reader.consumed_chars + (cuts[-1] if cuts else len(buffer))


def _has_nested_short_array(text: str, start: int, end: int) -> bool:
    """Whether ``text[start:end]`` holds an array of at most one element inside another array (rare: numbers only
    come nested like that in malformed records, which the checked path then reports)."""
    for match in _SHORT_ARRAY.finditer(text, start, end):
        before = match.start() - 1
        while text[before] in _WHITESPACE:
            before -= 1
        if text[before] in "[,":
            return True
    return False


def load_coco(
    path: str | os.PathLike,
    *,
    lenient: bool = False,
    report_path: str | os.PathLike | None = None,
    bbox_tolerance_px: float = 1.0,
) -> CocoDataset:
    """Load and check an Amateur Drawings (COCO) annotation file.

    Strict mode (default) raises :class:`AnnotationError` listing every problem with its location. Lenient mode
    skips bad records (and the annotations of skipped images), keeps their problems in ``dataset.skipped`` and,
    when ``report_path`` is given, writes the skip report there (see :func:`write_skip_report`).
    """
    path = Path(path)
    if not path.is_file():
        raise AnnotationError(f"{path}: annotation file not found")
    note_input(path)
    builder = DatasetBuilder(str(path), bbox_tolerance_px=bbox_tolerance_px)
    for key, value in iter_sections(path):
        builder.add_section(key, value)
    dataset = builder.finish(lenient=lenient)
    if report_path is not None:
        write_skip_report(report_path, str(path), dataset.skipped)
    return dataset


def write_skip_report(path: str | os.PathLike, source: str, problems: list[Problem]) -> Path:
    """Write what lenient loading skipped and why, as JSON."""
    skipped_records = sorted({(p.section, p.index) for p in problems if p.index is not None})
    report = {
        "source": source,
        "num_problems": len(problems),
        "num_skipped_records": {
            section: sum(1 for s, _ in skipped_records if s == section) for section in ("images", "annotations")
        },
        "problems": [p.to_dict() for p in problems],
    }
    return atomic_write_json(path, report, indent=1)


def save_coco(dataset: CocoDataset, path: str | os.PathLike) -> Path:
    """Write ``dataset`` as a COCO file, one record at a time (no whole-file string), atomically."""
    path = Path(path)
    dumps = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as handle:
            _write(handle, '{"info":', dataset.info, dumps, path, "info")
            _write(handle, ',"licenses":', dataset.licenses, dumps, path, "licenses")
            _write(handle, ',"categories":', dataset.categories, dumps, path, "categories")
            _write_array(handle, "images", (dataset.image_dict(r) for r in range(len(dataset.images))), dumps, path)
            _write_array(
                handle, "annotations", (dataset.annotation_dict(r) for r in range(len(dataset.annotations))), dumps, path
            )
            handle.write("}\n")
            handle.flush()
            os.fsync(handle.fileno())
    return path


def _write(handle, prefix: str, value, dumps, path: Path, key: str, number: int | None = None) -> None:
    try:
        handle.write(prefix + dumps(value))
    # NaN or infinity in a key the checks do not look at (allow_nan=False), or a lone surrogate that came in as a
    # JSON escape (UnicodeEncodeError is a ValueError).
    except ValueError as error:
        where = key if number is None else f"{key}[{number}] (id {value.get('id')})"
        raise AnnotationError(f"{path}: cannot write {where} as JSON: {error}") from error


def _write_array(handle, key: str, records, dumps, path: Path) -> None:
    handle.write(f',"{key}":[')
    for number, record in enumerate(records):
        _write(handle, ",\n" if number else "", record, dumps, path, key, number)
    handle.write("]")


def save_coco_dict(coco: dict, path: str | os.PathLike) -> Path:
    """Write an already-built COCO dict (small files: synthetic sets, tests) atomically."""
    return atomic_write_json(path, coco)
