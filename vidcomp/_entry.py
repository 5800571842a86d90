"""The ``vidcomp`` command's entry point: loads the command line, where a Ctrl-C during start-up ends cleanly."""

import sys


def main(argv=None) -> int:
    try:
        from .cli import main as run
    except KeyboardInterrupt:
        sys.stderr.write("vidcomp: interrupted\n")
        return 130
    return run(argv)
