"""Telling the user's Ctrl-C or SIGTERM from a ``KeyboardInterrupt`` (or any other ``BaseException``) that a
plug-in raises itself.

The commands' ``quadsim.cli.handled_signals`` installs ``on_sigint`` for SIGINT: it notes the signal and raises
``KeyboardInterrupt`` as Python's own handler does; its SIGTERM handler notes the signal too. The trial loop asks
``by_user`` about whatever escapes a filter's call: only what the user sent stops the command; anything else ends
that filter (its status), and the trial carries on.
"""

from __future__ import annotations

import signal
import threading

_received: list[int] = []  # the signals noted since the commands' handlers were installed


def note(signum: int) -> None:
    _received.append(signum)


def reset() -> None:
    _received.clear()


def on_sigint(signum, frame):
    """SIGINT as Python's default handler takes it (``KeyboardInterrupt``), noted first."""
    note(signum)
    raise KeyboardInterrupt


def by_user(err: BaseException) -> bool:
    """Whether ``err``, raised out of a plug-in's call, is the user stopping the command (and must propagate).

    An ``Exception`` never is. A ``BaseException`` is when a SIGINT or SIGTERM was noted. Otherwise a
    ``KeyboardInterrupt`` is the user's only where a real Ctrl-C could have raised it without being noted: in the
    main thread (signals are handled there only), under a SIGINT handler other than ``on_sigint``, ignoring or the
    default action (Python's own ``default_int_handler`` in a script that calls the trial directly, say)."""
    if isinstance(err, Exception):
        return False
    if _received:
        return True
    if not isinstance(err, KeyboardInterrupt) or threading.current_thread() is not threading.main_thread():
        return False
    return signal.getsignal(signal.SIGINT) not in (on_sigint, signal.SIG_IGN, signal.SIG_DFL)
