"""Reading TOML input files with one-line errors."""

from __future__ import annotations

import tomllib
from pathlib import Path

from ._errors import WitherInputError


def read_toml(path: str | Path, what: str) -> dict:
    """Parse a TOML file; a missing or malformed file is a `WitherInputError`.

    Arguments:
        path: the file.
        what: what the file is, for the message (e.g. ``"fruits file"``).

    Returns:
        The parsed table.
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise WitherInputError(f"{what} not found: {path}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise WitherInputError(f"cannot read {what} {path}: {e}") from None
