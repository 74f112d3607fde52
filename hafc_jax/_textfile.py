"""Reading a user's TOML file (sim config, sweep spec, tune spec) with every way it can be bad
as one line: not found, a directory or a device, unreadable, too large, not UTF-8 text, not
TOML, nested too deeply. No JAX, no NumPy: the spec readers use it before anything starts.
"""

from __future__ import annotations

import os
import stat
import tomllib
from pathlib import Path
from typing import Any

# A config or spec is a few kB; anything this large is not one (and /dev/zero never ends).
MAX_TOML_BYTES = 16 * 1024**2


def read_text(path: str | Path, what: str, error: type[Exception]) -> str:
    """The UTF-8 text of the regular file ``path``; otherwise ``error`` with one line naming
    ``what`` (e.g. "config"), the path and what is wrong."""
    p = Path(path)
    try:
        st = os.stat(p)
        if stat.S_ISDIR(st.st_mode):
            raise error(f"{what} {p} is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{what} {p} is not a regular file")
        if st.st_size > MAX_TOML_BYTES:
            raise error(f"{what} {p} is {st.st_size} bytes: too large for a TOML {what}")
        with open(p, "rb") as fh:
            data = fh.read(MAX_TOML_BYTES + 1)
    except FileNotFoundError:
        raise error(f"{what} {p} not found") from None
    except PermissionError:
        raise error(f"{what} {p} cannot be read: permission denied") from None
    except OSError as exc:
        raise error(f"{what} {p} cannot be read: {exc.strerror or exc}") from None
    if len(data) > MAX_TOML_BYTES:
        raise error(f"{what} {p} is over {MAX_TOML_BYTES} bytes: too large for a TOML {what}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = f"byte {exc.start} is {data[exc.start]:#04x}"
        raise error(f"{what} {p} is not a text (UTF-8) TOML file ({bad})") from None


def loads_toml(text: str) -> dict[str, Any]:
    """``tomllib.loads``, with nesting too deep for the parser's recursion as a
    ``tomllib.TOMLDecodeError`` (the callers report those as one line)."""
    try:
        return tomllib.loads(text)
    except RecursionError:
        raise tomllib.TOMLDecodeError("arrays or tables nested too deeply") from None
