"""What the studio's window tests share besides the ``studio`` fixture (tests/conftest.py)."""
from __future__ import annotations

import pytest

# The studio's panels need a screen larger than the xvfb fixture's default.
BIG_SCREEN = pytest.mark.parametrize("xvfb", ["1400x900x24"], indirect=True)


def centre(rect) -> tuple[float, float]:
    """The middle of a status file's rect (x0, y0, x1, y1), in window pixels."""
    x0, y0, x1, y1 = rect
    return (x0 + x1) / 2, (y0 + y1) / 2
