"""Small file helpers whose failures are a user's one-line FormatError."""
from __future__ import annotations

import json

from .errors import FormatError


def read_json(path, hint: str = ""):
    """The JSON document in ``path``; FormatError naming the file (and ``hint``) otherwise."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except OSError as err:
        raise FormatError(f"{path}: cannot read: {err.strerror or err}") from None
    except ValueError as err:
        raise FormatError(f"{path}: not JSON ({err}){'; ' + hint if hint else ''}") from None
