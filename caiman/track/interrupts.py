"""Interrupts that wait for the store: a stop signal never lands inside an MLflow store call.

A KeyboardInterrupt raised inside an sqlite transaction can leave SQLAlchemy's pooled connection
checked out and holding the database's write lock. Every later write, from this process (its own
"interrupted" mark) or any other, then waits out sqlite's 20 s busy timeout, again and again. So the
signal handlers of workers and of `caiman train` call `interrupt()`, which raises at once outside a
store call and, inside one, as soon as it returns.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from typing import TypeVar

T = TypeVar("T")
INTERRUPTED = "interrupted"  # the error tag of a run a stop signal ended (MLflow status KILLED)

_depth = 0  # store calls in progress on the main thread (signal handlers run there)
_pending = False  # a signal came during one


def interrupt(signum: int | None = None, frame: object = None) -> None:
    """A signal handler: raise KeyboardInterrupt now, or after the store call in progress returns."""
    global _pending
    if _depth:
        _pending = True
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def held() -> Iterator[None]:
    """Hold interrupts on the main thread until the block ends (blocks nest), then raise one that came:
    for store calls, and for a pair of them that must not be split (an error tag and the FAILED or KILLED status)."""
    global _depth, _pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if not _depth and _pending:
            _pending = False
            raise KeyboardInterrupt


def guarded(fn: Callable[..., T], *args, **kwargs) -> T:
    """`fn(*args, **kwargs)` with interrupts held until it returns (or raises)."""
    with held():
        return fn(*args, **kwargs)
