"""The `bff` entry point: the parser of every command, and errors turned into exit codes."""

from __future__ import annotations

import argparse
import contextlib
import difflib
import importlib
import os
import re
import signal
import sys
import warnings

from bff_jax._files import Busy, exclusive
from bff_jax.cli import cache, console, curve, evaluate, export, outputs, plot, predict, pretrained, prior, update
from bff_jax.errors import BffError

COMMANDS = (prior, update, evaluate, curve, plot, pretrained, export, predict)
# A value such as -40,-20 (a pair of negative numbers), which argparse would take for an option.
NEGATIVE_LIST = re.compile(r"-(\d|\.\d)[^,]*,")
# Commands that compute with JAX, and so use the compilation cache.
COMPILING = ("prior", "update", "evaluate", "curve", "export", "predict")


class OneLineParser(argparse.ArgumentParser):
    """argparse with errors on one line (no usage block), no abbreviated options (`--tra` is no `--tracks`),
    and an option that takes one value refused when given twice (argparse would keep the last silently)."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        tokens = sys.argv[1:] if args is None else list(args)
        seen: set[argparse.Action] = set()
        commands = any(isinstance(a, argparse._SubParsersAction) for a in self._actions)
        for token in tokens:
            if token == "--":
                break
            name = token.split("=", 1)[0]
            if not commands and name.startswith("--") and name not in self._option_string_actions:
                near = difflib.get_close_matches(name, list(self._option_string_actions), n=1, cutoff=0.75)
                self.error(f"unrecognized option {name}" + (f" (did you mean {near[0]}?)" if near else ""))
            action = self._option_string_actions.get(name)
            if action is None or isinstance(action, (argparse._AppendAction, argparse._HelpAction)):
                continue
            if action in seen:
                self.error(f"{'/'.join(action.option_strings)}: given twice (it takes one value)")
            seen.add(action)
        return super().parse_known_args(args, namespace)

    def parse_args(self, args=None, namespace=None):  # an unknown option is the command's error, not bff's
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:
            commands = next((a.choices for a in self._actions if isinstance(a, argparse._SubParsersAction)), {})
            commands.get(getattr(namespace, "command", None) or "", self).error(
                f"unrecognized arguments: {' '.join(extras)}"
            )
        return namespace


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="bff", description="Bayesian Floor Field maps of dynamics: priors, updates, evaluation and exports."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=OneLineParser)
    for command in COMMANDS:
        p = command.add_parser(sub)
        p.set_defaults(module=command.__name__)
        if p.prog.split()[-1] in COMPILING:
            cache.add_arguments(p)
    return parser


def _joined_negative_lists(argv: list[str]) -> list[str]:
    """`--origin -40,-20` as `--origin=-40,-20`: a list of negative numbers is the option's value."""
    out: list[str] = []
    for token in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and NEGATIVE_LIST.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def main(argv=None, mute_after_failure: bool = False) -> int:
    """Run one `bff` command; 0 on success, 2 (one line on stderr) on bad input, 130 on Ctrl-C.

    Bad input is a `BffError` or an `OSError` (a file system error the checks
    could not foresee); any other exception is a bug and keeps its traceback.
    With `mute_after_failure` (the console script), stderr stays muted after
    a failure's line, for the background noise of `console.stderr_kept_on_failure`,
    and after a success Ctrl-C, SIGTERM and SIGHUP are ignored (its files are
    written: the exit status says so); otherwise both are put back as they were.
    """
    args = build_parser().parse_args(_joined_negative_lists(sys.argv[1:] if argv is None else list(argv)))
    os.environ["MPLBACKEND"] = "Agg"  # figures are files: a display backend (or a misspelt one) is never needed
    stderr = sys.stderr
    sys.stderr = said = console.Closable(stderr)  # a warning or error to a reader that has gone stops nothing
    code = 2
    received: list[int] = []

    def terminate(signum, frame):  # as an exception, so that half-written temporaries are removed
        received.append(signum)
        raise SystemExit(128 + signum)

    def unraisable(event):  # the SIGTERM's exception raised inside a callback (a GC hook): said below, once
        if not (received and isinstance(event.exc_value, SystemExit)):
            hook(event)

    hangup = getattr(signal, "SIGHUP", None)  # a closed terminal or ssh session: as a SIGTERM
    previous = {sig: signal.signal(sig, terminate) for sig in (signal.SIGTERM, hangup) if sig is not None}
    hook, sys.unraisablehook = sys.unraisablehook, unraisable
    stdout = sys.stdout
    sys.stdout = console.Closable(stdout)  # a reader that stops early (| head) must not stop the work
    try:
        with warnings.catch_warnings(), contextlib.ExitStack() as locks:
            warnings.showwarning = console.one_line_warning  # catch_warnings restores it
            if args.command in COMPILING:
                console.check_jax_platform()
                cache.enable(cache.folder(args.compile_cache, args.no_compile_cache))
            outputs.check(args)
            paths = [path for _, path in outputs.planned(args)]
            for path in paths:
                locks.enter_context(exclusive(path))
            with outputs.all_or_nothing(paths):
                result = importlib.import_module(args.module).run(args)
        code = 0
    except BffError as err:
        print(f"bff {args.command}: {err}", file=said)
    except Busy as err:
        print(f"bff {args.command}: {err}", file=said)
    except OSError as err:
        print(f"bff {args.command}: {outputs.owner(args, err.filename)}: {err.strerror or err}", file=said)
    except Warning as err:  # raised as an error by the user's PYTHONWARNINGS=error or -W error
        print(f"bff {args.command}: {err} ({type(err).__name__}, raised as an error by -W error)", file=said)
    except MemoryError as err:
        print(f"bff {args.command}: out of memory ({err or 'MemoryError'}); nothing written", file=said)
    except KeyboardInterrupt:
        print(f"bff {args.command}: interrupted; nothing written", file=said)
        code = 130
    except SystemExit:
        if not received:
            raise
        print(f"bff {args.command}: terminated; nothing written", file=said)
        code = 128 + received[0]
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if code == 0 and mute_after_failure:  # the console script's files are whole: a late signal changes nothing
            for sig in (signal.SIGINT, *previous):
                signal.signal(sig, signal.SIG_IGN)
        sys.unraisablehook = hook
        sys.stdout = stdout
        handled = code != 0 and sys.exc_info()[0] is None  # a bug (an exception still on its way) keeps stderr
        with contextlib.suppress(OSError, ValueError):  # a reader of stderr that has gone
            stderr.flush()
        sys.stderr = open(os.devnull, "w") if handled and mute_after_failure else stderr  # noqa: SIM115
    if code:
        return code
    if received:  # a SIGTERM whose exception was swallowed (raised inside a callback): the files are whole
        print(f"bff {args.command}: terminated; what it wrote is complete", file=said)
        return 128 + received[0]
    if isinstance(result, list):
        out = console.Closable(sys.stdout)  # a reader that stopped early (| head) sees nothing more
        out.write("wrote " + ", ".join(str(p) for p in result) + "\n")
        out.flush()
    return 0


def run() -> None:
    """The console script `bff`.

    A standard stream the shell closed is written to the null device. After a failure or Ctrl-C the process
    ends at once (its temporaries are
    already removed): finalising the interpreter while XLA still compiles
    on other threads would abort with C++ runtime messages (exit 134).
    """
    for name in ("stdout", "stderr"):  # closed by the shell (2>&-): Python has None there; the work still runs
        if getattr(sys, name) is None:
            setattr(sys, name, open(os.devnull, "w"))  # noqa: SIM115
    code = main(sys.argv[1:], mute_after_failure=True)
    if code:
        sys.stdout.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
