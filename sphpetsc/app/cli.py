"""Command line: ``python -m sphpetsc CASE.py [case options] [PETSc options]``.

Case options are the keyword parameters of the case's ``setup(**params)`` (``--name value``,
listed with units and valid values by ``-help``), plus

``-o/--output DIR``   the output directory (default ``out/<case name>``, printed at start)
``--no-output``       write nothing (a dry run or a benchmark)
``--overwrite``       replace an earlier run in DIR (kept in ``DIR/previous`` until this run
                      completes); also ``-seepage_overwrite``

Everything else is handed to ``petsc4py.init`` before PETSc is imported, so ``-ts_type``,
``-snes_type``, ``-ksp_type``, ``-pc_type``, ``-log_view`` ... work as usual and the command
line wins over the defaults set in code. ``-seepage_restart DIR`` continues an earlier run.
Run in parallel with ``mpiexec -n 2 python -m mpi4py -m sphpetsc CASE.py`` (mpi4py aborts all
ranks on an uncaught exception instead of hanging).

Exit codes: 0 completed, 2 refused input (one line on stderr, no traceback), 3 the solver
failed (the output so far is kept), 4 a PETSc error, 130 interrupted (a checkpoint was written:
continue with ``-seepage_restart DIR``).
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import inspect
import logging
import shlex
import sys
from pathlib import Path

__all__ = ["main", "load_case", "case_parser", "split_arguments", "EXIT_CODES"]

EXIT_CODES = {"completed": 0, "input": 2, "solver": 3, "petsc": 4, "interrupted": 130}
_FLAGS = ("--overwrite", "--no-output")


class _CaseError(Exception):
    """A case file that cannot be loaded (reported in one line)."""


def load_case(path: str | Path):
    """Import a case file as a module; it must define ``setup(**params)``."""
    path = Path(path)
    if not path.is_file():
        raise _CaseError(f"case file {str(path)!r} not found")
    spec = importlib.util.spec_from_file_location(f"sphpetsc_case_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    if not callable(getattr(mod, "setup", None)):
        raise _CaseError(f"case file {str(path)!r} defines no setup(**params)")
    return mod


def _convert(default, name: str):
    def conv(text: str):
        if isinstance(default, bool):
            low = text.lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise argparse.ArgumentTypeError(f"expected a boolean, got {text!r}")
        if isinstance(default, int):
            try:
                return int(text)
            except ValueError:
                try:
                    return float(text)
                except ValueError:
                    raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if isinstance(default, float):
            try:
                return float(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if isinstance(default, str):
            return text
        try:
            return ast.literal_eval(text)
        except (ValueError, SyntaxError):
            return text

    conv.__name__ = name
    return conv


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2, no usage dump
        raise _CaseError(message)


def case_parser(mod, prog: str) -> argparse.ArgumentParser:
    """An argparse parser with one ``--name`` option per keyword parameter of ``setup``."""
    from .params import describe_parameters

    doc = (mod.__doc__ or "").strip()
    ap = _Parser(
        prog=prog, description=doc.splitlines()[0] if doc else None, add_help=False,
        epilog="Any other option is a PETSc option (e.g. -ts_type, -snes_type, -ksp_type, "
        "-pc_type, -log_view); -help also lists sphpetsc's -seepage_* options and PETSc's.",
    )
    ap.add_argument("-o", "--output", default=None,
                    help="output directory (default out/<case name>)")
    ap.add_argument("--no-output", action="store_true", help="write no output")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace an earlier run in the output directory")
    descriptions = dict(describe_parameters(mod.setup))
    for name, par in inspect.signature(mod.setup).parameters.items():
        if par.kind not in (par.KEYWORD_ONLY, par.POSITIONAL_OR_KEYWORD):
            continue
        default = None if par.default is inspect.Parameter.empty else par.default
        flag = f"--{name.replace('_', '-')}"
        ap.add_argument(flag, dest=name, default=default, type=_convert(default, "value"),
                        metavar="VALUE", help=descriptions.get(f"{flag} VALUE", ""))
    return ap


def split_arguments(args: list[str]) -> tuple[list, list]:
    """Split the command line into case options and PETSc options, by syntax alone.

    Case options are ``-o VALUE``, the flags ``--overwrite``/``--no-output`` and
    ``--name VALUE`` / ``--name=VALUE`` (double dash); every other token is PETSc's (single
    dash). The split happens before the case file is imported, because importing it may
    initialise PETSc, and PETSc must see its options first. (argparse alone would also read
    ``-options_left`` as ``-o ptions_left``.)
    """
    ours, petsc = [], []
    i = 0
    while i < len(args):
        a = args[i]
        if a in ("-h", "--help", "-help"):
            i += 1
        elif a in _FLAGS:
            ours.append(a)
            i += 1
        elif a.startswith("--") and "=" in a:
            ours.append(a)
            i += 1
        elif a.startswith("--") or a == "-o":
            ours.extend(args[i : i + 2])
            i += 2
        else:
            petsc.append(a)
            i += 1
    return ours, petsc


def _say(message: str, *, rank: int, code: int) -> int:
    if rank == 0:
        print(f"sphpetsc: {message}", file=sys.stderr, flush=True)
    return code


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    want_help = any(a in ("-help", "--help", "-h") for a in argv)
    if not argv or argv[0].startswith("-"):
        print(
            "usage: python -m sphpetsc CASE.py [-o OUTDIR] [--overwrite] [--param VALUE ...] "
            "[PETSc options]\n"
            "       python -m sphpetsc CASE.py -help   (case parameters, -seepage_* options, "
            "PETSc options)",
            file=sys.stderr,
        )
        return 0 if want_help else 2
    case_path, rest = argv[0], argv[1:]
    ours, petsc_args = split_arguments(rest)
    import petsc4py

    # -help is put in PETSc's options only after the case's own help is printed, so the
    # case parameters and -seepage_* options come first and PETSc's objects list theirs after
    petsc4py.init([sys.argv[0]] + petsc_args)
    from petsc4py import PETSc

    from ..errors import InputError, SolverError

    rank = PETSc.COMM_WORLD.rank
    logging.basicConfig(
        level=logging.INFO if rank == 0 else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        mod = load_case(case_path)
        ap = case_parser(mod, prog=f"python -m sphpetsc {case_path}")
        if want_help and rank == 0:
            ap.print_help()
        known = ap.parse_args(ours)
        params = _params(known)
        if want_help:
            PETSc.Options().setValue("help", "")
        if not want_help:  # refuse a used output directory before the (long) set-up
            from ..io.outdir import precheck

            precheck(PETSc.COMM_WORLD.tompi4py(), _output_directory(known, case_path, PETSc),
                     overwrite=known.overwrite or PETSc.Options().getBool(
                         "seepage_overwrite", False),
                     restart=PETSc.Options().hasName("seepage_restart"))
        sim = _simulation(mod.setup(**params))
        if want_help:
            if hasattr(sim, "describe"):  # sets up solvers from options, so PETSc lists them
                sim.describe()
            return 0
        outdir = _output_directory(known, case_path, PETSc)
        case = {"case_file": str(Path(case_path)), "case_parameters": params}
        summary = sim.run(outdir, overwrite=known.overwrite or None, case=case) or {}
    except (InputError, _CaseError) as exc:
        return _say(f"error: {exc}", rank=rank, code=EXIT_CODES["input"])
    except SolverError as exc:
        return _say(f"solver failed: {exc}", rank=rank, code=EXIT_CODES["solver"])
    except PETSc.Error as exc:
        return _say(f"PETSc error {exc.ierr}: see the PETSC ERROR lines above",
                    rank=rank, code=EXIT_CODES["petsc"])
    except KeyboardInterrupt:
        return _say("interrupted", rank=rank, code=EXIT_CODES["interrupted"])
    except Exception:
        # an error on some ranks only: the others may wait in a collective call forever
        # (petsc4py's exit-time garbage collection is collective too), so abort the job
        import traceback

        traceback.print_exc()
        sys.stderr.flush()
        if PETSc.COMM_WORLD.size > 1:
            PETSc.COMM_WORLD.tompi4py().Abort(1)
        raise
    if summary.get("status") == "interrupted":
        # the case parameters as given (a restart must be the same case), without -o and
        # --overwrite (the restart writes into the run's own directory)
        given, skip = [], False
        for a in ours:
            if skip:
                skip = False
            elif a in ("-o", "--output"):
                skip = True
            elif a != "--overwrite" and not a.startswith(("-o=", "--output=")):
                given.append(shlex.quote(a))
        _say(f"interrupted at t = {summary.get('t_final'):g} {summary.get('time_unit', '')}; "
             f"continue with: python -m sphpetsc {case_path} "
             f"{' '.join(given) + ' ' if given else ''}-seepage_restart "
             f"{summary.get('output_directory')}", rank=rank, code=0)
        return EXIT_CODES["interrupted"]
    return EXIT_CODES["completed"]


def _output_directory(known, case_path: str, PETSc) -> str | None:
    """-o, else the restart directory, else out/<case name>; None with --no-output."""
    if known.no_output:
        return None
    if known.output:
        return known.output
    restart = PETSc.Options().getString("seepage_restart", "")
    return restart or str(Path("out") / Path(case_path).stem)


def _simulation(obj):
    """A case's setup may return a solver or a Scene (then solved with the default solver)."""
    from ..scene.scene import Scene

    if isinstance(obj, Scene):
        from ..time import make_solver

        return make_solver(obj)
    return obj


def _params(ns: argparse.Namespace) -> dict:
    d = dict(vars(ns))
    for k in ("output", "overwrite", "no_output"):
        d.pop(k, None)
    return d
