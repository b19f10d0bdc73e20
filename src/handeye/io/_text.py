"""Text files as handeye reads them: checked UTF-8 bytes, numbers checked where read, and the rows
of delimited tables (CSV, TUM).

Every reader of a text format starts here: :func:`read_bytes` (UTF-8, no NUL byte, the first bad
byte named by line and column), :func:`finite_number` / :func:`_number` (a finite float or an
error naming where it stood).  Tables are parsed from the file's bytes in one vectorized pass
(:func:`_fast_rows`, ``numpy.loadtxt``: no Python object per row, no copy of the text); only when
that pass meets a bad value does the exact line-by-line parser (:func:`_slow_rows`) run, to name
the line and column.  A table's fields are separated by ``,``, ``;``, tabs or runs of spaces
(:func:`_delimiter`), and with ``;``, tabs or spaces a comma inside a number is a decimal comma.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from ..errors import InputFileError


def file_state(path) -> str:
    """``"file"``, ``"dir"``, ``"missing"``, or the operating system's reason (a name too long...)."""
    try:
        p = Path(path)
        return "file" if p.is_file() else "dir" if p.is_dir() else "missing" if not p.exists() else "other"
    except (OSError, ValueError) as e:
        return str(getattr(e, "strerror", None) or e)


def read_bytes(path) -> bytes:
    """The bytes of a UTF-8 text file, its byte-order mark dropped, checked as :func:`read_text`
    checks them (ASCII files, the common case, without decoding them)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputFileError(path, f"cannot read: {e.strerror or e}") from None
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if data.isascii():
        bad, what = data.find(b"\x00"), "NUL byte: this is a binary file, not text"
        if bad < 0:
            return data
    else:
        try:
            text = data.decode("utf-8")
            bad = text.find("\x00")
        except UnicodeDecodeError as e:
            bad, what = e.start, f"byte 0x{data[e.start]:02x} is not UTF-8 text (save the file as UTF-8)"
        else:
            if bad < 0:
                return data
            what = "NUL byte: this is a binary file, not text"
            bad = len(text[:bad].encode())
    line = data.count(b"\n", 0, bad) + 1
    col = bad - (data.rfind(b"\n", 0, bad) + 1) + 1
    raise InputFileError(path, f"column {col}: {what}", line)


def read_text(path) -> str:
    """The text of a file read as UTF-8 (a byte-order mark is dropped).

    Raises :class:`InputFileError` naming the line and column of the first byte that is not
    UTF-8 (also inside comments), of a NUL byte (a binary file), or when the file cannot be read.
    """
    return read_bytes(path).decode("utf-8")


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def _show(tok: str) -> str:
    tok = tok.strip()
    return repr(tok) if len(tok) <= 40 else f"'{tok[:20]}...' ({len(tok)} characters)"


def _number(tok: str, path, line, col) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise InputFileError(path, f"column {col!r}: {_show(tok)} is not a number", line) from None
    if not np.isfinite(v):
        raise InputFileError(path, f"column {col!r}: {_show(tok)} is not a finite number", line)
    return v


def finite_number(v, path, label: str) -> float:
    """A finite float from a parsed value or a text field (bool and other types refused, overflow
    caught), or an :class:`InputFileError` that starts with ``label`` (where the value stood)."""
    shown = v.strip() if isinstance(v, str) else v
    if isinstance(v, str) and v.strip() and _is_number(v):
        v = float(v)        # YAML 1.1 reads 1e-05 (no dot) as a string; XML fields are text
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputFileError(path, f"{label} {shown!r:.60} is not a number")
    try:
        f = float(v)
    except OverflowError:
        raise InputFileError(path, f"{label} {str(v)[:20]}... ({len(str(v))} digits) is too large") from None
    if not np.isfinite(f):
        raise InputFileError(path, f"{label} {shown!r} is not a finite number")
    return f


def _directives(comment: str, found: dict) -> None:
    """``# units: mm`` and ``# euler: ZYX deg`` lines before the header."""
    m = re.match(r"^\s*(units|euler)\s*[:=]\s*(.+?)\s*$", comment, re.IGNORECASE)
    if m:
        found[m.group(1).lower()] = m.group(2)


def _scan_head(text, start: int = 0):
    """Line number (counted from ``start``), text and start and end offsets of the first row with
    content at or after ``start``; the directives of the comment lines before it.  ``text`` is a
    str or UTF-8 bytes (the row is returned as a str)."""
    nl = "\n" if isinstance(text, str) else b"\n"
    pos, lineno, found = start, 0, {}
    n = len(text)
    while pos < n:
        end = text.find(nl, pos)
        end = n if end < 0 else end
        lineno += 1
        raw = text[pos:end]
        if not isinstance(raw, str):
            raw = raw.decode("utf-8")
        s, _, comment = raw.partition("#")
        if s.strip():
            return lineno, s.strip(), pos, end + 1, found
        if comment:
            _directives(comment, found)
        pos = end + 1
    return None, None, n, n, found


#: The field separators of a CSV file, as named in messages and in a result's ``inputs``.
DELIMITERS = {",": "comma", ";": "semicolon", "\t": "tab", None: "whitespace"}


def _delimiter(row: str):
    """The field separator of a header or first row: ``;``, tab, ``,`` or None (runs of spaces).
    A comma separates fields unless a field it delimits holds spaces (``1,5 2,5``: whitespace-
    separated numbers with decimal commas)."""
    if ";" in row:
        return ";"
    if "\t" in row:
        return "\t"
    if "," in row and not any(len(t.split()) > 1 for t in row.split(",")):
        return ","
    return None


def _split(s: str, delim) -> list:
    """The fields of one line (quotes allowed with a delimiter; stripped)."""
    if delim is None:
        return s.split()
    return [t.strip() for t in next(csv.reader([s], delimiter=delim, skipinitialspace=True))]


def _field(tok: str, decimal_comma: bool) -> str:
    return tok.replace(",", ".") if decimal_comma else tok


_COMMA_TO_DOT = bytes.maketrans(b",", b".")


def _slow_rows(data: bytes, start: int, first_line: int, width: int, usecols: list, names: list, path, id_col,
               delim, decimal_comma):
    """The exact line-by-line parser: a table of the used columns, the line numbers, the ids.

    Raises at the first line with a wrong column count or a token that is not a finite number
    (shown as written, decimal comma and all)."""
    table, lines, ids = [], [], []
    for k, raw in enumerate(data[start:].decode("utf-8").splitlines()):
        lineno = first_line + k
        s = raw.split("#", 1)[0].strip()
        if not s:
            continue
        row = _split(s, delim)
        if len(row) != width:
            sep = "" if delim == "," else f" ({DELIMITERS[delim]}-separated, as the first row)"
            raise InputFileError(path, f"expected {width} columns{sep}, found {len(row)}", lineno)
        vals = []
        for c in usecols:
            tok = row[c]
            if decimal_comma and "," in tok and "." in tok:
                raise InputFileError(path, f"column {names[c]!r}: {_show(tok)} has both a decimal comma and a point "
                                           "(thousands separators are not read)", lineno)
            try:
                vals.append(_number(_field(tok, decimal_comma), path, lineno, names[c]))
            except InputFileError:
                _number(tok, path, lineno, names[c])     # names the token as written
                raise
        table.append(vals)
        lines.append(lineno)
        if id_col is not None:
            ids.append(row[id_col].strip())
    return np.array(table, dtype=float).reshape(-1, len(usecols)), lines, ids


def _content_lines(data: bytes, start: int, first_line: int) -> list:
    """The line numbers of the rows with content (not blank, not only a comment) from ``start``."""
    return [first_line + k for k, raw in enumerate(data[start:].split(b"\n")) if raw.split(b"#", 1)[0].strip()]


def _fast_rows(data: bytes, start: int, first_line: int, width: int, delim, decimal_comma: bool):
    """The table of all ``width`` columns and its line numbers in one vectorized pass
    (``numpy.loadtxt`` over the file's bytes, no Python object per row), or None when the body
    needs the exact parser (a non-numeric field, a wrong column count, a bad number)."""
    if decimal_comma:
        buf = io.BytesIO(data[start:].translate(_COMMA_TO_DOT))
    else:
        buf = io.BytesIO(data)          # shares the bytes: no copy
        buf.seek(start)
    try:
        a = np.loadtxt(io.TextIOWrapper(buf, encoding="utf-8"), delimiter=delim, comments="#",
                       quotechar='"' if delim is not None else None, dtype=float, ndmin=2)
    except ValueError:
        return None
    del buf
    if a.shape[1] != width or not np.isfinite(a).all():
        return None
    n_lines = data.count(b"\n", start) + (len(data) > start and not data.endswith(b"\n"))
    if len(a) == n_lines:
        return a, range(first_line, first_line + n_lines)
    lines = _content_lines(data, start, first_line)     # comments or blank lines between rows
    return (a, lines) if len(lines) == len(a) else None
