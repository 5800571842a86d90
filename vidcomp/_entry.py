"""The ``vidcomp`` command's entry point: loads the command line, where a Ctrl-C during start-up ends cleanly."""

import signal
import sys


def _unraisable(args):
    """Ctrl-C that lands in a library's callback (numba's compiler calls back into Python while it loads
    its cache) cannot be raised there: Python would print it as "Exception ignored" with a traceback and
    go on.  It is raised again at once instead, to end the command at the next Python line."""
    if issubclass(args.exc_type, KeyboardInterrupt):
        signal.raise_signal(signal.SIGINT)
        return
    sys.__unraisablehook__(args)


def main(argv=None) -> int:
    sys.unraisablehook = _unraisable
    try:
        from .cli import main as run
    except KeyboardInterrupt:
        sys.stderr.write("vidcomp: interrupted\n")
        return 130
    return run(argv)
