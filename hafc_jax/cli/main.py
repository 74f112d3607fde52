"""``hafc`` entry point: a thin dispatcher over one module per sub-command.

Every command module exposes ``add_parser(subparsers)`` (registers its arguments and sets
``func``) and keeps its imports of JAX-heavy code inside the function it runs, so that
``hafc --help`` stays fast. Errors that are the user's (bad config, missing file) are raised as
:class:`UserError` and printed as one line with exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# Sub-command modules, in the order `hafc --help` lists them.
COMMANDS = (
    "linearize",
    "simulate",
    "sweep",
    "inspect",
    "plot",
    "analyze",
    "compare",
    "study",
    "paper",
    "grad",
    "tune",
)


class UserError(Exception):
    """A problem with what the user asked for; printed as one line, exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hafc",
        description="Hybrid adaptive flight control of the damaged NASA GTM T2 (JAX).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"hafc_jax.cli._{name}")
        except ModuleNotFoundError as exc:  # a command not built yet is simply not offered
            if exc.name == f"hafc_jax.cli._{name}":
                continue
            raise
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    import hafc_jax
    from hafc_jax.cache import enable_compilation_cache

    hafc_jax.enable_x64()  # the entry point sets the precision; importing the package does not
    enable_compilation_cache()  # XLA's compilations persist (HAFC_JAX_CACHE=0: off)
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except BrokenPipeError:
        # `hafc inspect f.h5 | head`: the reader has gone; stop quietly (128 + SIGPIPE, as a
        # command killed by the signal reports) and keep Python's exit flush from failing.
        _silence_stdout()
        return 141
    except UserError as exc:
        print(f"hafc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError) as exc:
        print(f"hafc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path under a regular file, a full disk, an I/O error: one line
        print(f"hafc {args.command}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hafc {args.command}: interrupted", file=sys.stderr)
        return 130


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (captured): nothing to silence
        pass


if __name__ == "__main__":  # python -m hafc_jax.cli.main: run the package's module, whose
    # UserError the sub-commands raise (this __main__ copy would not catch it)
    from hafc_jax.cli.main import main as _main

    sys.exit(_main())
