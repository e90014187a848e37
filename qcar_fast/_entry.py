"""The ``qcar-fast`` console script: signals first, then the command line.

This module imports nothing heavy, so that the handlers are in place before numba, pyarrow and
typer load: SIGTERM and SIGHUP then end a run exactly as Ctrl-C does (an exception that every
``finally`` sees, so temporary files are removed), with one line on stderr and exit code
128 + the signal's number, and an interrupt while the program is still importing exits quietly
too.  It holds no command logic (``cli``).
"""

from __future__ import annotations

import signal
import sys

HANDLED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # ended like Ctrl-C; SIGKILL cannot be
received: list[int] = []  # the signals that arrived, in order (the first one decides the exit code)


class Terminated(KeyboardInterrupt):
    """A handled signal, raised in the main thread where the run is; a KeyboardInterrupt so that
    everything that cleans up after Ctrl-C cleans up after it too."""


def _on_signal(signum: int, _frame: object) -> None:
    received.append(signum)
    if len(received) == 1:  # later signals are recorded only: they must not cut the clean-up short
        raise Terminated(signum)


def install() -> None:
    """Route the handled signals to ``_on_signal`` (main thread only)."""
    for sig in HANDLED:
        signal.signal(sig, _on_signal)


def exit_code() -> int:
    """128 + the first handled signal received (130 for Ctrl-C when none was recorded)."""
    return 128 + (received[0] if received else signal.SIGINT)


def describe() -> str:
    """Words for what ended the run, for the one line on stderr."""
    if not received or received[0] == signal.SIGINT:
        return "interrupted"
    return f"terminated by {signal.Signals(received[0]).name}"


def run() -> None:
    """Entry point of the console script."""
    install()
    try:
        from qcar_fast.cli import main
    except BaseException:
        # A signal inside an extension module's import surfaces as that module's ImportError
        # (numpy: "PyCapsule_Import could not import module ..."): what ended it was the signal.
        if not received:
            raise
        sys.stderr.write(f"Error: {describe()} while starting; nothing was written\n")
        sys.exit(exit_code())
    code = main()
    exit_now_if_a_kernel_runs(code)
    sys.exit(code)


def exit_now_if_a_kernel_runs(code: int) -> None:
    """After a signal, end the process at once if a sweep's worker thread is still inside a
    kernel call (a call of one block over 1e6 steps and more lasts seconds, and the interpreter's
    shutdown would wait for it).  Everything that cleans up has run by now: ``main`` returned."""
    sweep = sys.modules.get("qcar_fast.sweep")
    if code >= 128 and sweep is not None and sweep.kernel_busy():
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
