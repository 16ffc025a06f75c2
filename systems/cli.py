"""How the ``python -m systems.*`` entry points report bad input: one line, exit code, no traceback.

A bad argument is a usage error (exit 2), a bad or unreadable file a data error (exit 1); either is
one line on stderr naming the argument or file, with nothing written. ``--debug`` shows the
traceback instead.
"""

from __future__ import annotations

import argparse
import sys

USAGE, DATA = 2, 1


class CliError(Exception):
    """A bad argument (``code`` 2) or file (``code`` 1), said in one line."""

    def __init__(self, message: str, code: int = USAGE):
        super().__init__(message)
        self.code = code


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (``prog: error: ...``), exit 2; adds ``--debug``."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.add_argument("--debug", action="store_true", help="show tracebacks of errors")

    def error(self, message):
        self.exit(USAGE, f"{self.prog}: error: {message} (see --help)\n")


def run(parser: Parser, body, argv=None) -> int:
    """Parse ``argv`` and run ``body(args)``; a CliError (or, with the library's own messages, a
    ValueError / KeyError / OSError) becomes one line and its exit code unless ``--debug``."""
    args = parser.parse_args(argv)
    try:
        return body(args)
    except CliError as e:
        if args.debug:
            raise
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return e.code
    except (ValueError, KeyError, OSError) as e:
        if args.debug:
            raise
        text = e.args[0] if isinstance(e, KeyError) and e.args else e
        print(f"{parser.prog}: error: {text}", file=sys.stderr)
        return DATA


def check_object_name(library, name: str, option: str = "--object") -> str:
    """``name`` if the object library has it, else a usage error naming the option."""
    names = library.all_names()
    if name not in names:
        import difflib
        close = difflib.get_close_matches(name, names, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else f" ({len(names)} objects, e.g. {', '.join(names[:3])})"
        raise CliError(f"{option} {name!r}: no such object in the library{hint}")
    return name
