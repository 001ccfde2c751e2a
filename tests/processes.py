"""Helpers for tests that run formnav in a child process and signal it."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """Give the child the default Ctrl-C handling (``preexec_fn`` of ``subprocess.Popen``).

    A shell without job control starts background commands with SIGINT ignored, and a
    Python child then keeps it ignored; the interrupt tests must not depend on how the
    test run itself was started.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)
