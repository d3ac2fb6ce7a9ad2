"""``wheelchair-ppr``: one console command, one module of :mod:`wheelchair_ppr.commands` per subcommand.

Each module named in :data:`COMMANDS` defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``, and declares which arguments name files it reads (``INPUTS``) and writes
(``OUTPUTS``), as argument ``dest`` names; ``finish_arguments(args)``, if defined, fills defaults
that depend on other arguments. A user's mistake (:class:`~learning.errors.UserInputError`, a
missing file) exits 2 with one line on stderr, never a traceback.

The rule for outputs lives here, for every command alike: an output naming one of the inputs or
another output is refused before any work; outputs are renamed into place only when the whole
run succeeded (:func:`~learning.fileio.deferred_writes`); SIGTERM is an interrupt, so that no
temporary file is left behind.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from contextlib import ExitStack, contextmanager, redirect_stdout
from pathlib import Path

from learning.errors import UserInputError
from learning.fileio import deferred_writes, is_standard_output
from wheelchair_ppr import __version__
from wheelchair_ppr.parallel import one_blas_thread

DESCRIPTION = "Predictive Policy Representations on a grid world and a PyBullet wheelchair"

#: The subcommands, in the order ``--help`` lists them (modules of :mod:`wheelchair_ppr.commands`; a
#: hyphen in a name is an underscore in the module's).
COMMANDS = ["demo", "rollout", "map", "render", "learn", "inspect", "evaluate", "detect", "reproduce",
            "results", "validate", "calibrate", "drive", "compare-drives", "assist"]


def one_line(text: str) -> str:
    """A message on one line whatever the user typed: control characters (a newline in an
    argument or a file name) shown escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as argparse does, but shorter
        self.exit(2, f"{self.prog}: error: {one_line(message)}\n")


class Terminated(BaseException):
    """SIGTERM, SIGHUP (the terminal closed) or SIGQUIT (Ctrl-\\), raised where the run is so
    that ``finally`` blocks clean up as on Ctrl-C; ``signum`` is the signal."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(signum)
        self.signum = signum


#: The signals that end a run as an exception (no temporary file left behind); each exits with
#: 128 + its number, as the shell reports a process the signal killed.
ENDING_SIGNALS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP", "SIGQUIT") if hasattr(signal, name))


@contextmanager
def _terminate_as_exception():
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated(signum)

    # a signal the parent set to be ignored stays ignored (nohup's SIGHUP, the SIGQUIT of a job
    # that a shell started with &): those runs are meant to outlive the terminal
    previous = {signum: signal.signal(signum, handler) for signum in ENDING_SIGNALS
                if signal.getsignal(signum) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for signum, before in previous.items():
            signal.signal(signum, before)


def command_module(name: str):
    """The module of a subcommand (a hyphen in the name is an underscore in the module's)."""
    return importlib.import_module(f"wheelchair_ppr.commands.{name.replace('-', '_')}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser. With ``only`` (a command's name) that command's module alone is
    imported and given its arguments; the others are listed by name (what parsing that command
    needs: every module imported costs a start-up its own imports, learners and all)."""
    parser = _Parser(prog="wheelchair-ppr", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"wheelchair-ppr {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMANDS:
        if only is not None and name != only:
            sub.add_parser(name)
            continue
        module = command_module(name)
        command = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(_run=module.run, _module=module, _parser=command)
    return parser


def given_options(parser: argparse.ArgumentParser, words: list[str]) -> set[str]:
    """The ``dest`` of every option the user typed (``--name``, ``--name=value`` or a prefix
    argparse accepts for it), so that a command can refuse one its run would ignore."""
    options = {s: a.dest for a in parser._actions for s in a.option_strings}
    given = set()
    for word in words:
        if word == "--":
            break
        name = word.split("=", 1)[0]
        if name in options:
            given.add(options[name])
        elif name.startswith("--"):
            matches = {d for s, d in options.items() if s.startswith(name)}
            if len(matches) == 1:
                given |= matches
    return given


def declared_paths(args: argparse.Namespace) -> tuple[list[tuple[str, Path]], list[tuple[str, Path]]]:
    """The (option, path) pairs of the files a parsed command reads and writes."""
    from wheelchair_ppr.commands.common import map_files

    module, parser = args._module, args._parser
    label = {a.dest: (a.option_strings[-1] if a.option_strings else (a.metavar or a.dest))
             for a in parser._actions}

    def pairs(dests):
        out = []
        for dest in dests:
            value = getattr(args, dest, None)
            if dest == "map_path":
                out.extend(("--map", p) for p in map_files(value))
            elif value is not None:
                out.append((label[dest], Path(value)))
        return out

    return pairs(getattr(module, "INPUTS", ())), pairs(getattr(module, "OUTPUTS", ()))


_SIGNAL_WORDS = {getattr(signal, "SIGHUP", None): "hung up (the terminal closed)",
                 getattr(signal, "SIGQUIT", None): "quit"}


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout is no file (a test's capture)
        pass


def main(argv: list[str] | None = None) -> int:
    from wheelchair_ppr.commands.common import check_paths

    words = sys.argv[1:] if argv is None else argv
    # the command is the first word (the top level's own options take no values); without one,
    # or for the top level's help, every command is loaded
    first = next((str(w) for w in words if not str(w).startswith("-")), None)
    parser = build_parser(first if first in COMMANDS else None)
    if argv is not None and any("\x00" in str(a) for a in argv):  # no shell passes one; Python may
        parser.error("an argument holds a NUL character")
    args = parser.parse_args(argv)
    if hasattr(args, "_parser"):
        args._given = given_options(args._parser, [str(w) for w in words])
    try:
        # the stack is left last, so a redirection entered in it also covers the lines that
        # deferred_writes prints when it ends
        with ExitStack() as lines_elsewhere:
            # one BLAS thread, as in every worker: the same bytes on any machine and with any --jobs
            with _terminate_as_exception(), deferred_writes(), one_blas_thread():
                finish = getattr(args._module, "finish_arguments", None)
                if finish is not None:
                    finish(args)
                for dest in (*getattr(args._module, "INPUTS", ()), *getattr(args._module, "OUTPUTS", ())):
                    if getattr(args, dest, None) == "":  # Path("") is the current folder: say what was typed
                        raise UserInputError(f"{dest.removesuffix('_path')}: an empty file name")
                inputs, outputs = declared_paths(args)
                check_paths(inputs, outputs)
                if any(is_standard_output(path) for _, path in outputs):
                    # an output is the stream itself (--out /dev/stdout | next-program): the
                    # command's own lines go to stderr, so the stream holds the file and nothing else
                    lines_elsewhere.enter_context(redirect_stdout(sys.stderr))
                return int(args._run(args) or 0)
    except BrokenPipeError:
        # the reader of stdout went away (| head): stop quietly, as Unix tools do, with SIGPIPE's
        # status; stdout is pointed at /dev/null so that Python's exit flush cannot fail again
        _silence_stdout()
        return 141
    except UserInputError as exc:
        print(f"wheelchair-ppr {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except (FileNotFoundError, IsADirectoryError, PermissionError, NotADirectoryError) as exc:
        print(f"wheelchair-ppr {args.command}: error: {one_line(f'{exc.filename}: {exc.strerror}')}",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"wheelchair-ppr {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated as exc:
        try:  # after a hang-up the terminal may be gone
            print(f"wheelchair-ppr {args.command}: {_SIGNAL_WORDS.get(exc.signum, 'terminated')}", file=sys.stderr)
        except (OSError, ValueError, AttributeError):
            pass
        return 128 + int(exc.signum)


if __name__ == "__main__":
    sys.exit(main())
