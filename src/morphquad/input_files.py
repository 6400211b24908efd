"""Reading the files users give (scenario, vehicle, sweep, TOGT race, flight log): one place for
what every reader must refuse before a parser or a schema sees the content.

* Text: UTF-8, with or without a UTF-8 byte-order mark (accepted and dropped).  A UTF-16/32 file
  (its byte-order mark), a binary file (NUL bytes) or another encoding (Latin-1, say) is refused,
  naming the encoding problem and the byte offset; so is a second byte-order mark (doubled at the
  start, or inside the text, with its line and column), which a parser would report as a bad
  first statement.  At most :data:`MAX_TEXT_BYTES` are read.
* Structure: TOML, JSON and YAML are parsed with nesting capped at :data:`MAX_DEPTH` levels (a
  file nested a few hundred deep is refused, named, instead of exhausting the stack); duplicate
  keys are refused in all three; YAML anchors and aliases are refused (an alias bomb expands
  exponentially before any schema could look at it), and YAML tags other than the standard ones
  are refused by the safe loader.

Every problem raises :class:`~morphquad.errors.InputFileError` naming the file.
"""

from __future__ import annotations

import codecs
import errno
from pathlib import Path
from typing import Any

from morphquad.errors import InputFileError

MAX_TEXT_BYTES = 20_000_000
"""Largest scenario, vehicle, sweep or race file read (20 MB; the largest built-in is a few kB)."""
MAX_DEPTH = 32
"""Deepest nesting of tables/lists a file may have (the deepest legitimate one has 4 levels)."""

_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32"),
    (codecs.BOM_UTF32_BE, "UTF-32"),
    (codecs.BOM_UTF16_LE, "UTF-16"),
    (codecs.BOM_UTF16_BE, "UTF-16"),
)


def os_problem(exc: OSError) -> str:
    """A short reason for an ``OSError`` of a path (the name-too-long case named as such)."""
    if exc.errno == errno.ENAMETOOLONG:
        return "the path (or a name in it) is longer than the file system allows"
    return exc.strerror or str(exc)


def _probe(path: str | Path, test: str) -> bool:
    try:
        return bool(getattr(Path(path), test)())
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise InputFileError(f"{path}: {os_problem(exc)}") from None
        return False
    except ValueError:  # a NUL byte in the path
        raise InputFileError(f"{path!r}: not a valid path") from None


def is_file(path: str | Path) -> bool:
    """``Path.is_file``, but a path too long for the file system is refused by name
    (:class:`InputFileError`) and an unreadable one answers False."""
    return _probe(path, "is_file")


def is_dir(path: str | Path) -> bool:
    """``Path.is_dir`` with the refusals of :func:`is_file`."""
    return _probe(path, "is_dir")


def decode_text(raw: bytes, source: str) -> str:
    """UTF-8 text of ``raw`` (a UTF-8 byte-order mark dropped), or a named refusal (another
    encoding, binary, or a second byte-order mark: doubled at the start, or inside the text)."""
    for bom, name in _BOMS:
        if raw.startswith(bom):
            raise InputFileError(
                f"{source}: is {name} text (it starts with a {name} byte-order mark); save it as UTF-8"
            )
    if raw.startswith(codecs.BOM_UTF8):
        raw = raw[len(codecs.BOM_UTF8) :]
    nul = raw.find(b"\x00")
    if nul >= 0:
        raise InputFileError(
            f"{source}: is not a text file (a NUL byte at offset {nul}: binary, or UTF-16 without a byte-order mark)"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputFileError(
            f"{source}: is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start} cannot be decoded; "
            "Latin-1 or another encoding?): save it as UTF-8"
        ) from None
    stray = text.find("\ufeff")
    if stray == 0:
        raise InputFileError(
            f"{source}: starts with two UTF-8 byte-order marks (bytes EF BB BF EF BB BF; an editor or tool added "
            "one twice): save it as UTF-8 with at most one"
        )
    if stray > 0:
        line = text.count("\n", 0, stray) + 1
        column = stray - (text.rfind("\n", 0, stray) + 1) + 1
        raise InputFileError(
            f"{source}: line {line}, column {column}: a byte-order mark (U+FEFF, bytes EF BB BF) inside the text "
            "(files joined together?): remove it"
        )
    return text


def read_text(path: str | Path, *, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a user's file (module docstring).

    Raises
    ------
    InputFileError
        Missing, unreadable, too large, not UTF-8 text (named).
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise InputFileError(f"{p}: is {size} bytes, more than the {max_bytes} a file of this kind may have")
        with open(p, "rb") as fh:
            raw = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read: {os_problem(exc)}") from None
    return decode_text(raw, str(p))


def check_depth(obj: Any, source: str, limit: int = MAX_DEPTH) -> Any:
    """``obj`` (parsed dicts and lists) if it is nested at most ``limit`` levels, else a refusal."""
    stack = [(obj, 1)]
    while stack:
        x, d = stack.pop()
        if isinstance(x, dict):
            items = list(x.values())
        elif isinstance(x, (list, tuple)):
            items = list(x)
        else:
            continue
        if d > limit:
            raise InputFileError(f"{source}: is nested more than {limit} levels deep")
        stack.extend((v, d + 1) for v in items)
    return obj


def _too_deep(source: str) -> InputFileError:
    return InputFileError(f"{source}: is nested more than {MAX_DEPTH} levels deep")


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """A TOML document (duplicate keys are refused by the TOML grammar), nesting capped."""
    import tomllib

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(f"{source}: invalid TOML: {exc}") from None
    except RecursionError:
        raise _too_deep(source) from None
    return check_depth(data, source)


def parse_json(text: str, source: str) -> Any:
    """A JSON document with duplicate keys refused and nesting capped."""
    import json

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in items:
            if k in out:
                raise InputFileError(f"{source}: the key {k!r} appears twice in one object")
            out[k] = v
        return out

    try:
        data = json.loads(text, object_pairs_hook=pairs)
    except json.JSONDecodeError as exc:
        raise InputFileError(f"{source}: invalid JSON: {exc}") from None
    except RecursionError:
        raise _too_deep(source) from None
    return check_depth(data, source)


def parse_yaml(text: str, source: str) -> Any:
    """A YAML document by the safe loader, with aliases, duplicate keys and deep nesting refused."""
    import yaml

    class Loader(yaml.SafeLoader):
        depth = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise InputFileError(
                    f"{source}: line {event.start_mark.line + 1}: YAML aliases (*{event.anchor}) are not accepted; "
                    "write the value out"
                )
            if self.check_event(yaml.MappingStartEvent, yaml.SequenceStartEvent):
                self.depth += 1
                if self.depth > MAX_DEPTH:
                    raise _too_deep(source)
                try:
                    return super().compose_node(parent, index)
                finally:
                    self.depth -= 1
            return super().compose_node(parent, index)

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    dup = key in seen
                except TypeError:  # an unhashable key: the base class says so
                    break
                if dup:
                    raise InputFileError(
                        f"{source}: line {key_node.start_mark.line + 1}: the key {key!r} appears twice in one mapping"
                    )
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    try:
        return check_depth(yaml.load(text, Loader=Loader), source)
    except yaml.YAMLError as exc:
        raise InputFileError(f"{source}: invalid YAML: {exc}") from None
    except RecursionError:
        raise _too_deep(source) from None


MAX_LOG_BYTES = 2_000_000_000
"""Largest flight-log CSV read (2 GB)."""


def read_csv_columns(
    path: str | Path, columns: tuple[str, ...], *, optional: tuple[str, ...] = (), max_bytes: int = MAX_LOG_BYTES
) -> dict[str, Any]:
    """The named columns of a CSV with a header row, as float arrays (N,) (columns matched by
    name after stripping spaces; other columns ignored; blank lines skipped).  ``optional``
    columns are returned only when the header has them.

    Raises
    ------
    InputFileError
        Not UTF-8 text (named, with the offset), empty, malformed CSV, a column missing or named
        twice, a missing or non-numeric cell (with its line number).
    """
    import csv
    import io

    import numpy as np

    p = Path(path)
    text = read_text(p, max_bytes=max_bytes)
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        header = next(reader, None)
        if header is None:
            raise InputFileError(f"{p}: empty file (a CSV with a header row is needed)")
        header = [h.strip() for h in header]
        missing = [c for c in columns if c not in header]
        if missing:
            shown = ", ".join(h[:30] for h in header[:12]) + (", ..." if len(header) > 12 else "")
            raise InputFileError(f"{p}: missing column(s) {', '.join(missing)} (the header has: {shown})")
        wanted = [*columns, *(c for c in optional if c in header)]
        twice = [c for c in wanted if header.count(c) > 1]
        if twice:
            raise InputFileError(f"{p}: column(s) {', '.join(twice)} appear twice in the header")
        idx = [header.index(c) for c in wanted]
        rows = []
        for row in reader:
            if not row or not any(cell.strip() for cell in row):
                continue
            try:
                rows.append([float(row[i]) for i in idx])
            except (ValueError, IndexError):
                raise InputFileError(f"{p}: line {reader.line_num}: missing or non-numeric value") from None
    except csv.Error as exc:
        raise InputFileError(f"{p}: line {reader.line_num}: malformed CSV ({exc})") from None
    arr = np.asarray(rows, dtype=float).reshape(-1, len(wanted))
    bad = ~np.isfinite(arr)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise InputFileError(f"{p}: column {wanted[c]}: a NaN or infinite value (data row {r + 1})")
    return {c: arr[:, k] for k, c in enumerate(wanted)}
