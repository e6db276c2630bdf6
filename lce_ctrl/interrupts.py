"""Ctrl-C and SIGTERM that are not lost, and held while a finished result is moved in.

Two things go wrong with interrupts in a process that calls CasADi:

* CasADi polls for interrupts inside its own calls and, now and then, drops the
  KeyboardInterrupt it saw (measured: 3 of 40 SIGTERMs raised during a stream of
  ``law.function`` calls never reached the caller). The handlers installed by
  :func:`interrupts_raise` therefore also set a flag, and the loops that call
  CasADi step by step (the simulator) look at it with :func:`check_interrupt`.
* A result (a run folder, a set of generated files) is written aside, then moved
  in by renames. An interrupt between two renames would leave half of the old
  set and half of the new one, so :func:`interrupts_held` blocks the signals for
  that moment: they stay pending and arrive as soon as the block ends.
* A child process that must be stopped on an interrupt is lost if the KeyboardInterrupt is
  raised while ``subprocess.Popen`` starts it; :class:`DeferredInterrupts` raises it once
  the caller has the process.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
from collections.abc import Callable, Iterator
from typing import Any, NoReturn

#: the signals that stop a command cleanly: Ctrl-C, SIGTERM, and SIGHUP (the terminal closed, an ssh session
#: dropped: at its default it killed a bench run with no result and no line)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
_SIGNALS = set(STOP_SIGNALS)
_requested = False
_depth = 0  # how many interrupts_raise blocks are open


def _raise_interrupt(signum: int, frame: object) -> None:
    global _requested
    _requested = True  # kept even if the KeyboardInterrupt below is swallowed on its way up
    raise KeyboardInterrupt


def is_mangled_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is a KeyboardInterrupt that CasADi turned into another error on its way up.

    A signal handler that raises while CasADi's SWIG code is running can surface as
    ``SystemError: ... returned a result with an exception set`` whose cause is the
    KeyboardInterrupt (seen once in a CI run, from numpy's conversion of a CasADi result).
    """
    seen: set[int] = set()
    link: BaseException | None = exc
    while link is not None and id(link) not in seen:
        if isinstance(link, KeyboardInterrupt):
            return True
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return False


def interrupt_requested() -> bool:
    """True once a handler of :func:`interrupts_raise` ran inside its block (False outside any block)."""
    return _requested


def check_interrupt() -> None:
    """Raise KeyboardInterrupt if an interrupt arrived and was lost on its way (e.g. inside CasADi)."""
    if _requested:
        raise KeyboardInterrupt


@contextlib.contextmanager
def interrupts_raise() -> Iterator[None]:
    """For the ``with`` block: SIGTERM and SIGHUP raise KeyboardInterrupt as Ctrl-C does, and all set the flag.

    Only signals left at their default (SIGTERM's and SIGHUP's kill the process without
    clean-up; SIGINT's raises KeyboardInterrupt) and only on the main thread;
    the earlier handlers are restored afterwards. The flag is cleared when the
    outermost block starts and ends, so :func:`check_interrupt` outside any
    block never raises, and an interrupt noted in an outer block is still
    there after an inner one (a tool's whole run around a suite's own block).
    """
    global _requested, _depth
    old: dict[int, Any] = {}
    counted = False
    try:
        # the set-up inside the try, and held: a signal right after a handler went in is raised once the
        # set-up is whole, and the finally below undoes it (raised before the try, it left the handler
        # installed and the block counted as open for good)
        with interrupts_held():
            if _depth == 0:
                _requested = False
            _depth += 1
            counted = True
            try:
                for sig, default in ((signal.SIGTERM, signal.SIG_DFL), (signal.SIGHUP, signal.SIG_DFL),
                                     (signal.SIGINT, signal.default_int_handler)):
                    if signal.getsignal(sig) is default:
                        old[sig] = default  # noted before the swap: restored even if a signal cuts in
                        signal.signal(sig, _raise_interrupt)
            except ValueError:  # not the main thread: signals go to the main thread's handlers
                old.clear()
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if counted:
            _depth -= 1
            if _depth == 0:
                _requested = False


@contextlib.contextmanager
def interrupts_held() -> Iterator[None]:
    """Block SIGINT / SIGTERM / SIGHUP in this thread for the ``with`` block (a no-op where the platform cannot)."""
    try:
        before = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    except (AttributeError, OSError, ValueError):  # no pthread_sigmask on this platform
        yield
        return
    try:
        yield
    finally:
        # the mask as it was (an unblock would also release a block made before, e.g. an outer hold's)
        signal.pthread_sigmask(signal.SIG_SETMASK, before)  # a pending Ctrl-C is raised here


class DeferredInterrupts:
    """From creation until :meth:`deliver`, a SIGINT / SIGTERM is noted instead of raised.

    For starting a child process that must be stopped on Ctrl-C: a KeyboardInterrupt raised
    inside ``subprocess.Popen(...)`` (it waits there for the child's exec) loses the child, which
    then runs on unattended. Blocking the signals (:func:`interrupts_held`) will not do there: the
    child inherits the blocked mask. Only handlers that are Python functions are replaced
    (``SIG_DFL`` / ``SIG_IGN`` keep their effect), and only on the main thread, the one Python
    runs handlers on.
    """

    def __init__(self) -> None:
        self._old: dict[int, Any] = {}
        self._noted: list[int] = []
        with interrupts_held():  # a signal during the swap waits for it: never half swapped
            for sig in sorted(_SIGNALS):
                if callable(signal.getsignal(sig)):
                    try:
                        self._old[sig] = signal.signal(sig, self._note)
                    except ValueError:  # not the main thread: signals go to the main thread's handlers
                        break

    def _note(self, signum: int, frame: object) -> None:
        self._noted.append(signum)

    def deliver(self) -> None:
        """Put the handlers back and run the first noted signal's (KeyboardInterrupt for Ctrl-C); again: a no-op."""
        with interrupts_held():
            old, self._old = self._old, {}
            for sig, handler in old.items():
                signal.signal(sig, handler)
            noted, self._noted = self._noted, []
        if noted:
            old[noted[0]](noted[0], None)


def run_tool(main: Callable[[], int]) -> NoReturn:
    """Run a ``tools/`` script's ``main`` and exit as a Unix tool does.

    Ctrl-C or SIGTERM: one line ``NAME: interrupted`` and status 130 (128 + SIGINT),
    also when CasADi swallowed the KeyboardInterrupt on its way (the flag of
    :func:`interrupts_raise` is looked at when ``main`` returns); output into a
    closed pipe (``| head``): quiet, status 141 (128 + SIGPIPE); else ``main``'s status.
    """
    name = sys.argv[0].rsplit("/", 1)[-1]
    try:
        with interrupts_raise():
            status = main()
            check_interrupt()
        sys.stdout.flush()  # inside the try: a closed pipe shows here, not in the interpreter's last flush
    except (KeyboardInterrupt, SystemError) as exc:  # a SystemError only when it is an interrupt CasADi mangled
        if not isinstance(exc, KeyboardInterrupt) and not is_mangled_interrupt(exc):
            raise
        print(f"{name}: interrupted", file=sys.stderr)
        sys.exit(130)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # (the interpreter's last flush)
        sys.exit(141)
    sys.exit(status)
