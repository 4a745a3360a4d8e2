"""Command line: ``python -m sphpetsc CASE.py [case options] [PETSc options]``.

Case options are the keyword parameters of the case's ``setup(**params)`` (``--name value``),
plus ``-o/--output OUTDIR``. Everything else is handed to ``petsc4py.init`` before PETSc is
imported, so ``-ts_type``, ``-snes_type``, ``-ksp_type``, ``-pc_type``, ``-log_view`` ... work as
usual and the command line wins over the defaults set in code. ``-help`` prints the case
options and then PETSc's own help. Run in parallel with
``mpiexec -n 2 python -m mpi4py -m sphpetsc CASE.py`` (mpi4py aborts all ranks on an uncaught
exception instead of hanging).
"""

from __future__ import annotations

import argparse
import ast
import importlib.util
import inspect
import logging
import sys
from pathlib import Path

__all__ = ["main", "load_case", "case_parser", "split_arguments"]


def load_case(path: str | Path):
    """Import a case file as a module; it must define ``setup(**params)``."""
    path = Path(path)
    if not path.is_file():
        raise SystemExit(f"sphpetsc: case file {str(path)!r} not found")
    spec = importlib.util.spec_from_file_location(f"sphpetsc_case_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    if not callable(getattr(mod, "setup", None)):
        raise SystemExit(f"sphpetsc: case file {str(path)!r} defines no setup(**params)")
    return mod


def _convert(default):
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
                return float(text)
        if isinstance(default, float):
            return float(text)
        if isinstance(default, str):
            return text
        try:
            return ast.literal_eval(text)
        except (ValueError, SyntaxError):
            return text

    return conv


def case_parser(mod, prog: str) -> argparse.ArgumentParser:
    """An argparse parser with one ``--name`` option per keyword parameter of ``setup``."""
    doc = (mod.__doc__ or "").strip()
    ap = argparse.ArgumentParser(
        prog=prog, description=doc.splitlines()[0] if doc else None, add_help=False,
        epilog="Any other option is a PETSc option (e.g. -ts_type, -snes_type, -ksp_type, "
        "-pc_type, -log_view); -help also lists PETSc's.",
    )
    ap.add_argument("-o", "--output", default=None, help="output directory")
    for name, par in inspect.signature(mod.setup).parameters.items():
        if par.kind not in (par.KEYWORD_ONLY, par.POSITIONAL_OR_KEYWORD):
            continue
        default = None if par.default is inspect.Parameter.empty else par.default
        ap.add_argument(
            f"--{name.replace('_', '-')}", dest=name, default=default, type=_convert(default),
            help=f"case parameter (default: {default!r})",
        )
    return ap


def split_arguments(args: list[str]) -> tuple[list, list]:
    """Split the command line into case options and PETSc options, by syntax alone.

    Case options are ``-o VALUE`` and ``--name VALUE`` / ``--name=VALUE`` (double dash);
    every other token is PETSc's (single dash). The split happens before the case file is
    imported, because importing it may initialise PETSc, and PETSc must see its options
    first. (argparse alone would also read ``-options_left`` as ``-o ptions_left``.)
    """
    ours, petsc = [], []
    i = 0
    while i < len(args):
        a = args[i]
        if a in ("-h", "--help", "-help"):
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


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    want_help = any(a in ("-help", "--help", "-h") for a in argv)
    if not argv or argv[0].startswith("-"):
        print(
            "usage: python -m sphpetsc CASE.py [-o OUTDIR] [--param VALUE ...] [PETSc options]\n"
            "       python -m sphpetsc CASE.py -help   (case parameters and PETSc options)",
            file=sys.stderr,
        )
        return 0 if want_help else 2
    case_path, rest = argv[0], argv[1:]
    ours, petsc_args = split_arguments(rest)
    import petsc4py

    petsc4py.init([sys.argv[0]] + petsc_args + (["-help"] if want_help else []))
    from petsc4py import PETSc

    mod = load_case(case_path)
    ap = case_parser(mod, prog=f"python -m sphpetsc {case_path}")
    if want_help and PETSc.COMM_WORLD.rank == 0:
        ap.print_help()
    known = ap.parse_args(ours)

    logging.basicConfig(
        level=logging.INFO if PETSc.COMM_WORLD.rank == 0 else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if want_help:
        sim = mod.setup(**_params(known))
        if hasattr(sim, "describe"):  # sets up solvers from options, so PETSc lists them
            sim.describe()
        return 0
    sim = mod.setup(**_params(known))
    sim.run(known.output)
    return 0


def _params(ns: argparse.Namespace) -> dict:
    d = dict(vars(ns))
    d.pop("output", None)
    return d


if __name__ == "__main__":
    sys.exit(main())
