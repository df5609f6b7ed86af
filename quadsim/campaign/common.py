"""What every room of the campaign says with: the command's name, and an exception in one line."""

from __future__ import annotations

PROG = "python -m quadsim.campaign"


def _one_line(err: BaseException) -> str:
    text = str(err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0]}" if text else type(err).__name__
