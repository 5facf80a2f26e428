"""Decimal time text to exact int64 nanoseconds, strictly.

A stamp is ``[+|-]DIGITS[.DIGITS][(e|E)[+|-]DIGITS]`` in ASCII: one sign at
most, digits on at least one side of the point, an exponent of at most
:data:`MAX_EXPONENT_DIGITS` digits. A cell longer than :data:`MAX_NUMBER_CHARS`
is refused by its length before anything is parsed, and an exponent by its
size before the number is scaled, so no cell costs more than its length. Every
value that does not fit int64 nanoseconds is an error, never a wrapped number.
"""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Context, Decimal, InvalidOperation
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from imuprop.errors import InputError

#: Digits after the point that make a unit into nanoseconds.
TIME_SCALE_DIGITS = {"s": 9, "ms": 6, "us": 3, "ns": 0}
#: The longest numeric cell read: a nanosecond stamp has 20 characters, seconds with 18 decimals 40.
MAX_NUMBER_CHARS = 64
#: The most digits an exponent may have.
MAX_EXPONENT_DIGITS = 4
_INT64_MAX = 2**63 - 1
_STRICT = Context(prec=MAX_NUMBER_CHARS + 30, rounding=ROUND_HALF_UP, Emax=10**6, Emin=-(10**6))

StrArray = NDArray[np.str_]
#: Rows parsed at a time.
_BLOCK_ROWS = 1 << 13


def _first(mask: NDArray[np.bool_]) -> int | None:
    return int(np.argmax(mask)) if np.any(mask) else None


def _grammar(text: StrArray) -> tuple[NDArray[np.bool_], NDArray[np.bool_], StrArray, StrArray, StrArray]:
    """Where the grammar fails, where a sign is ``-``, and the integer, fraction and exponent text."""
    body = np.char.lstrip(text, "+-")
    signs = np.char.str_len(text) - np.char.str_len(body)
    negative = np.char.startswith(text, "-")
    mantissa, mark, exponent = (np.char.partition(np.char.lower(body), "e")[..., k] for k in range(3))
    ip, _, fp = (np.char.partition(mantissa, ".")[..., k] for k in range(3))
    exp_digits = np.char.lstrip(exponent, "+-")
    exp_signs = np.char.str_len(exponent) - np.char.str_len(exp_digits)
    ascii_only = np.char.str_len(np.char.encode(text, "utf-8")) == np.char.str_len(text)
    ok = ascii_only & (signs <= 1)
    ok &= (np.char.isdigit(ip) | ((ip == "") & (fp != ""))) & (np.char.isdigit(fp) | (fp == ""))
    has_exp = mark != ""
    exp_ok = np.char.isdigit(exp_digits) & (exp_signs <= 1) & (np.char.str_len(exp_digits) <= MAX_EXPONENT_DIGITS)
    ok &= ~has_exp | exp_ok
    return ~ok, negative, ip, fp, np.where(has_exp, exponent, "")


def parse_time_ns(values: StrArray, unit: str, path: Path, column: str, first_row: int = 0) -> NDArray[np.int64]:
    """Parse decimal time text in ``unit`` (s, ms, us, ns) exactly to int64 ns.

    Digits beyond a nanosecond round half away from zero. Exponent notation is
    parsed exactly too (through :class:`decimal.Decimal`, row by row, after its
    size is checked).

    Raises:
        InputError: an empty, overlong or malformed cell, or a value outside the
            int64 nanosecond range (its data row named, counting ``first_row`` rows
            before ``values``: a table read block by block names rows of the table).
    """
    if values.dtype.kind == "i" and unit == "ns":  # integers Arrow parsed (imuprop.readers.tabular)
        return values.astype(np.int64, copy=False)
    where = f"{path}: time column {column!r}"
    digits = TIME_SCALE_DIGITS[unit]
    # In blocks, so that the text arrays made on the way stay a fixed size whatever the column's length.
    parts = [
        _parse_block(values[k : k + _BLOCK_ROWS], digits, where, first_row + k)
        for k in range(0, values.size, _BLOCK_ROWS)
    ]
    return np.concatenate(parts) if parts else np.zeros(0, np.int64)


def _parse_block(values: StrArray, digits: int, where: str, first: int) -> NDArray[np.int64]:
    """:func:`parse_time_ns` of the rows ``first..`` in ``values``; errors name their data rows."""
    text = np.char.strip(values)
    long = _first(np.char.str_len(text) > MAX_NUMBER_CHARS)
    if long is not None:
        raise InputError(
            f"{where}: expected a number of at most {MAX_NUMBER_CHARS} characters, found "
            f"{len(str(text[long]))} characters {str(text[long])[:20]!r}… in data row {first + long + 1}"
        )
    bad, negative, ip, fp, exponent = _grammar(text)
    i = _first(bad)
    if i is not None:
        raise InputError(f"{where}: expected a number, found {str(values[i])!r} in data row {first + i + 1}")
    has_exp = exponent != ""
    ip = np.where((ip == "") | has_exp, "0", ip)
    padded = np.char.ljust(np.where(has_exp, "", fp), digits + 1, "0")
    whole = np.char.add(ip, np.array([s[:digits] for s in padded]) if digits else "")
    try:
        magnitude = whole.astype(np.uint64)
    except (ValueError, OverflowError):
        magnitude = np.full(whole.shape, np.iinfo(np.uint64).max, dtype=np.uint64)  # each row sorted out below
        for k, w in enumerate(whole.tolist()):
            magnitude[k] = min(int(w), 2**64 - 1)
    round_up = np.array([s[digits] >= "5" for s in padded], dtype=np.uint64) if padded.size else magnitude * 0
    over = magnitude > np.uint64(2**63)
    magnitude = np.where(over, np.uint64(0), magnitude) + round_up
    over |= magnitude > np.where(negative, np.uint64(2**63), np.uint64(_INT64_MAX))
    i = _first(over & ~has_exp)
    if i is not None:
        raise InputError(f"{where}: {str(values[i])!r} in data row {first + i + 1} is outside the int64 ns range")
    out: NDArray[np.int64] = np.where(negative, (np.uint64(0) - magnitude), magnitude).view(np.int64)
    for k in np.flatnonzero(has_exp).tolist():  # the block's grammar is checked above
        out[k] = _checked_decimal_to_ns(str(text[k]), digits, where, f" in data row {first + k + 1}")
    return out


def decimal_to_ns(text: str, digits: int, where: str, row: str = "") -> int:
    """One decimal text (exponent allowed) times ``10**digits``, rounded half away from zero, as int64.

    Raises:
        InputError: malformed, overlong, or outside int64 (``where`` leads the message, ``row`` follows the value).
    """
    text = text.strip()
    if len(text) > MAX_NUMBER_CHARS:
        raise InputError(f"{where}: expected a number of at most {MAX_NUMBER_CHARS} characters, found {len(text)}{row}")
    if _grammar(np.array([text]))[0][0]:
        raise InputError(f"{where}: expected a number, found {text!r}{row}")
    return _checked_decimal_to_ns(text, digits, where, row)


def _checked_decimal_to_ns(text: str, digits: int, where: str, row: str) -> int:
    """:func:`decimal_to_ns` of a stripped ``text`` already held to the grammar and its length."""
    try:
        value = Decimal(text)
    except InvalidOperation:
        raise InputError(f"{where}: expected a number, found {text!r}{row}") from None
    if value.is_zero():
        return 0
    # adjusted() is the power of ten of the leading digit: past 19 after scaling, it cannot fit int64.
    if value.adjusted() + digits > 19:
        raise InputError(f"{where}: {text!r}{row} is outside the int64 ns range")
    if value.adjusted() + digits < -2:
        return 0
    ns = int(value.scaleb(digits, context=_STRICT).to_integral_value(context=_STRICT))
    if not -(2**63) <= ns <= _INT64_MAX:
        raise InputError(f"{where}: {text!r}{row} is outside the int64 ns range")
    return ns


__all__ = ["MAX_EXPONENT_DIGITS", "MAX_NUMBER_CHARS", "TIME_SCALE_DIGITS", "decimal_to_ns", "parse_time_ns"]
