"""Validation of command-line values at the edge, before any long work.

Every check raises :class:`~gridresponder.errors.InputError` with one line naming the option
and the problem (the CLI turns it into ``error: ...`` on stderr and exit code 2). Call them at
the top of a command, before anything is built, solved or trained.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from gridresponder.errors import InputError

#: Largest magnitude a float32 DNP3 analog output can carry.
FLOAT32_MAX = 3.4028234663852886e38
#: Largest seed: seeds also reach numpy's legacy ``np.random.seed`` (SB3), which takes 32 bits.
SEED_MAX = 2**32 - 1
#: Longest duration option, s (a year; ``threading`` waits overflow far above it).
SECONDS_MAX = 365 * 24 * 3600.0
#: Last day of the year a profile has (days are 0-based, 52 weeks).
DAY_MAX = 363
#: The first 16 bytes of every SQLite 3 database file.
SQLITE_HEADER = b"SQLite format 3\x00"


def port(option: str, value: int, *, allow_zero: bool = False) -> int:
    """A TCP port: 1–65535 (0 too, meaning "a free one", when ``allow_zero``)."""
    low = 0 if allow_zero else 1
    if not low <= value <= 65535:
        raise InputError(f"{option} must be a TCP port in {low}..65535, got {value}")
    return value


def port_block(option: str, first: int, n: int) -> int:
    """``n`` consecutive TCP ports from ``first`` (0: free ports, always fine) stay in 1–65535."""
    port(option, first, allow_zero=True)
    if first and first + n - 1 > 65535:
        raise InputError(
            f"{option} {first}: no room for {n} outstation ports "
            f"({first}..{first + n - 1} passes 65535)"
        )
    return first


def dnp3_address(option: str, value: int) -> int:
    """A DNP3 link address: 0–65519 (65520–65535 are reserved for broadcast and self)."""
    if not 0 <= value <= 65519:
        raise InputError(f"{option} must be a DNP3 address in 0..65519, got {value}")
    return value


def count(option: str, value: int, *, minimum: int = 1, maximum: int | None = None) -> int:
    """An integer count in ``[minimum, maximum]``."""
    if value < minimum or (maximum is not None and value > maximum):
        where = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise InputError(f"{option} must be an integer {where}, got {value}")
    return value


def seed(option: str, value: int) -> int:
    """A random seed: 0 to 2**32 - 1."""
    if not 0 <= value <= SEED_MAX:
        raise InputError(f"{option} must be a seed in 0..{SEED_MAX}, got {value}")
    return value


def day(option: str, value: int) -> int:
    """A day of the year: 0–363."""
    if not 0 <= value <= DAY_MAX:
        raise InputError(f"{option} must be in 0..{DAY_MAX}, got {value}")
    return value


def hour(option: str, value: int) -> int:
    """An hour of the day: 0–23."""
    if not 0 <= value <= 23:
        raise InputError(f"{option} must be in 0..23, got {value}")
    return value


def number(
    option: str,
    value: float,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
) -> float:
    """A finite number, optionally bounded (``positive``: strictly above 0)."""
    if not math.isfinite(value):
        raise InputError(f"{option} must be a finite number, got {value}")
    if positive and value <= 0:
        raise InputError(f"{option} must be above 0, got {value}")
    if minimum is not None and value < minimum:
        raise InputError(f"{option} must be at least {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise InputError(f"{option} must be at most {maximum}, got {value}")
    return value


def seconds(option: str, value: float, *, positive: bool = False) -> float:
    """A duration in seconds: finite, at least 0 (above 0 when ``positive``), at most a year."""
    number(option, value, minimum=0.0, positive=positive)
    if value > SECONDS_MAX:
        raise InputError(f"{option} must be at most {SECONDS_MAX:.0f} s (a year), got {value}")
    return value


def float32(option: str, value: float) -> float:
    """A finite number a float32 can hold (DNP3 analog outputs)."""
    number(option, value)
    if abs(value) > FLOAT32_MAX:
        raise InputError(f"{option} does not fit a 32-bit float: {value}")
    return value


def output_file(option: str, path: Path) -> Path:
    """A file to write: not a directory; its folder is created if missing and must be writable.

    Raises:
        InputError: the path is a directory, a parent is a file, or the folder or the file is
            not writable.
    """
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory, expected a file")
    _writable_dir(option, path.parent)
    if path.exists() and not os.access(path, os.W_OK):
        raise InputError(f"{option} {path} is not writable")
    return path


def sqlite_file(option: str, path: Path) -> Path:
    """A SQLite database to open or create: a file to write, empty or already a SQLite database.

    Raises:
        InputError: what :func:`output_file` refuses, or a file that is not a SQLite database.
    """
    output_file(option, path)
    if path.is_file() and path.stat().st_size:
        try:
            with path.open("rb") as f:
                head = f.read(len(SQLITE_HEADER))
        except OSError as exc:
            raise InputError(f"{option} {path} cannot be read: {exc.strerror}") from None
        if head != SQLITE_HEADER:
            raise InputError(f"{option} {path} is not a SQLite database")
    return path


def output_dir(option: str, path: Path) -> Path:
    """A folder to write into: created if missing; must not be a file and must be writable."""
    if path.exists() and not path.is_dir():
        raise InputError(f"{option} {path} is a file, expected a folder")
    _writable_dir(option, path)
    return path


def input_file(option: str, path: Path) -> Path:
    """A file to read: it exists, is not a folder and is readable (a pipe such as /dev/stdin is)."""
    if path.is_dir():
        raise InputError(f"{option} {path} is a directory, expected a file")
    if not path.exists():
        raise InputError(f"{option} {path} does not exist")
    if not os.access(path, os.R_OK):
        raise InputError(f"{option} {path} is not readable")
    return path


def _writable_dir(option: str, folder: Path) -> None:
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{option}: {parent} is a file, not a folder")
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{option}: cannot create {folder}: {exc.strerror}") from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"{option}: folder {folder} is not writable")


__all__ = [
    "DAY_MAX",
    "FLOAT32_MAX",
    "SECONDS_MAX",
    "SEED_MAX",
    "SQLITE_HEADER",
    "count",
    "day",
    "dnp3_address",
    "float32",
    "hour",
    "input_file",
    "number",
    "output_dir",
    "output_file",
    "port",
    "port_block",
    "seconds",
    "seed",
    "sqlite_file",
]
