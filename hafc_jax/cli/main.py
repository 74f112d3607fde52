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

from hafc_jax.cli.errors import UserError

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
    "report",
)


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors as one line, exit 2, like every other error of ``hafc``
    (argparse prints the usage block first). ``add_subparsers`` makes its sub-parsers of this
    class too."""

    def error(self, message: str):
        message = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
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
    _jax_defaults()
    key = _prefetch(args.command, sys.argv[1:] if argv is None else list(argv))
    try:
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        if key is not None and code == 0:
            from hafc_jax.cache.programs import finish_prefetch

            finish_prefetch(key)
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


# commands whose stored programs are prepared in the background from the manifest of their
# last run with the same arguments (hafc_jax/cache/prefetch.py)
PREFETCHED = ("simulate", "sweep", "analyze", "grad", "tune", "study", "paper")


def _prefetch(command: str, argv: list[str]) -> str | None:
    """Start preparing the programs this command called last time (its manifest's key, None
    for a command that compiles nothing of its own or with the caches off)."""
    from hafc_jax.cache import cache_enabled

    if command not in PREFETCHED or not cache_enabled():
        return None
    from hafc_jax.cache.programs import start_prefetch

    return start_prefetch(command, argv)


def entry() -> None:
    """The ``hafc`` console script: ``main`` on the command line, then a quick exit.

    After the command (its files closed, stdout and stderr flushed) and the ``atexit`` handlers
    (h5py's, Dask's: they still run), the process ends with ``os._exit``: the interpreter's own
    teardown of every module and object (about 0.9-1.4 s after a sweep on this machine, issue
    22: "a sweep's process lingers after printing its summary") frees only memory, which the
    operating system takes back at once. So does JAX's ``clean_up`` handler (it clears JAX's
    caches and destroys the backends: 0.17 s after a ``hafc tune``), which is left out; its
    other part, shutting down ``jax.distributed``, has nothing to do here (hafc never starts
    it)."""
    import atexit
    import os

    code = main()
    _skip_jax_teardown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):  # a reader gone, a stream closed: nothing to keep
            pass
    atexit._run_exitfuncs()
    os._exit(code)


def _skip_jax_teardown() -> None:
    """Take JAX's ``clean_up`` out of the ``atexit`` handlers (``entry``), unless JAX is not
    imported or ``jax.distributed`` runs (its shutdown is in there)."""
    import atexit

    api = sys.modules.get("jax._src.api")
    state = getattr(sys.modules.get("jax._src.distributed"), "global_state", None)
    clean_up = getattr(api, "clean_up", None)  # None if JAX is not imported (or renamed it)
    if clean_up is not None and getattr(state, "client", None) is None:
        atexit.unregister(clean_up)


def _jax_defaults() -> None:
    """Float64, the persistent compilation cache and one host device per core for whatever
    command runs JAX. The entry point sets them; importing the package does not. Through JAX's
    environment variables when JAX is not imported yet (so ``hafc inspect`` and ``--help`` never
    start JAX); an in-process caller that imported JAX keeps its devices."""
    import hafc_jax
    from hafc_jax.cache import cache_dir, cache_enabled, enable_compilation_cache
    from hafc_jax.host_devices import host_devices_env

    if "jax" in sys.modules:  # imported already (an in-process caller): set it directly
        hafc_jax.enable_x64()
        enable_compilation_cache()
        return
    if not hafc_jax.float32_requested():
        os.environ.setdefault("JAX_ENABLE_X64", "1")
    try:  # the batch is split over them (HAFC_JAX_DEVICES=1: one device, no sharding)
        os.environ.update(host_devices_env())
    except ValueError as exc:  # a bad HAFC_JAX_DEVICES: one line, exit 2
        print(f"hafc: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    if cache_enabled():  # XLA's compilations persist (HAFC_JAX_CACHE=0: off)
        path = cache_dir() / "jax"
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:  # an unwritable cache folder costs the cache, nothing else
            return
        os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(path))
        # programs that took >= 0.1 s to compile (JAX's default is 1 s: the analysis' program,
        # the small batches' and the setup's programs were compiled again in every process;
        # a warm `hafc tune`, by hand: 15.2 -> 13.4 s, medians of 3 interleaved, docs/tuning.md
        # 6b)
        os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.1")


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real stdout (captured): nothing to silence
        pass


if __name__ == "__main__":  # python -m hafc_jax.cli.main: run the package's module, whose
    # UserError the sub-commands raise (this __main__ copy would not catch it)
    from hafc_jax.cli.main import entry as _entry

    _entry()
