"""Every ``-seepage_*`` option in one registry: type, default, unit, meaning, valid values.

The solver objects read their options through :func:`get`, which range-checks the value
(command line first, then the value the case file passed, then the default) and raises an
:class:`~sphpetsc.errors.InputError` with one clear line naming the option. The registry also
feeds ``-help`` (:func:`describe`) and the start-up check that refuses unknown ``-seepage_*``
options with a suggestion (:func:`check_unknown`). PETSc's own options are PETSc's; those that
no object used are reported at the end of a run (:func:`unused_petsc_options`).
"""

from __future__ import annotations

import ctypes
import difflib
import math
from dataclasses import dataclass
from typing import Any, Callable

from ..errors import InputError

__all__ = ["Option", "OPTIONS", "register", "get", "given", "describe", "check_unknown",
           "unused_petsc_options", "check_petsc_types", "PREFIX"]

PREFIX = "seepage_"


@dataclass(frozen=True)
class Option:
    """One ``-seepage_<name>`` option.

    Attributes
    ----------
    name : without the prefix (``"cfl"``).
    kind : ``float``, ``int``, ``str`` or ``bool``.
    default : the default when neither the command line nor the case sets it (None: computed
        by the solver, described in ``valid``/``meaning``).
    unit : physical unit ("" if none; "T" stands for the case's time unit).
    meaning : one line.
    valid : the valid values, as the user reads them.
    check : predicate on a value (None: any value of ``kind``; non-finite reals are refused).
    choices : the valid strings of a ``str`` option.
    applies : ``"all"``, ``"explicit"`` or ``"implicit"`` (the integrators that read it).
    """

    name: str
    kind: type
    default: Any
    unit: str
    meaning: str
    valid: str = ""
    check: Callable[[Any], bool] | None = None
    choices: tuple[str, ...] | None = None
    applies: str = "all"

    @property
    def flag(self) -> str:
        return f"-{PREFIX}{self.name}"


OPTIONS: dict[str, Option] = {}


def register(name: str, kind: type, default: Any, unit: str, meaning: str, *, valid: str = "",
             check: Callable[[Any], bool] | None = None, choices=None,
             applies: str = "all") -> Option:
    """Add an option to the registry (idempotent for the same definition)."""
    opt = Option(name, kind, default, unit, meaning, valid or _valid_text(kind, choices),
                 check, tuple(choices) if choices else None, applies)
    OPTIONS[name] = opt
    return opt


def _valid_text(kind, choices) -> str:
    if choices:
        return " | ".join(choices)
    return {float: "a finite real", int: "an integer", bool: "true | false",
            str: "a string"}.get(kind, "")


def _petsc_options():
    from petsc4py import PETSc

    return PETSc.Options()


def given(name: str) -> bool:
    """True if ``-seepage_<name>`` is on the command line (or in PETSC_OPTIONS)."""
    return _petsc_options().hasName(PREFIX + name)


def _parse(opt: Option, text: str):
    low = str(text).strip().lower()
    if opt.kind is bool:
        if low in ("", "1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError
    if opt.kind is int:
        value = float(low)
        if not value.is_integer():
            raise ValueError
        return int(value)
    if opt.kind is float:
        return float(low)
    return str(text)


def get(name: str, default: Any = None, *, source: str = "the case file") -> Any:
    """The value of ``-seepage_<name>``: command line, else ``default``, else the registry's.

    Raises
    ------
    InputError
        One line: the option, the bad value, and the valid values.
    """
    opt = OPTIONS[name]
    opts = _petsc_options()
    if opts.hasName(PREFIX + name):
        text = opts.getString(PREFIX + name, "")
        where = f"{opt.flag} {text}".rstrip()
        try:
            value = _parse(opt, text)
        except (TypeError, ValueError):
            raise InputError(f"{where}: expected {opt.valid}") from None
    else:
        value = opt.default if default is None else default
        where = f"{opt.flag} = {value!r} (from {source})"
        if value is None:
            return None
        if opt.kind in (int, float) and not isinstance(value, bool):
            value = opt.kind(value) if opt.kind is float or float(value).is_integer() else value
    _validate(opt, value, where)
    return value


def _validate(opt: Option, value: Any, where: str) -> None:
    if opt.kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{where}: expected {opt.valid}")
        if opt.kind is int and not float(value).is_integer():
            raise InputError(f"{where}: expected an integer ({opt.valid})")
        if isinstance(value, float) and math.isnan(value):
            raise InputError(f"{where}: not a number; valid: {opt.valid}")
    if opt.choices and value not in opt.choices:
        close = difflib.get_close_matches(str(value), opt.choices, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise InputError(f"{where}: unknown value{hint}; valid: {' | '.join(opt.choices)}")
    if opt.check is not None and not opt.check(value):
        raise InputError(f"{where}: out of range; valid: {opt.valid}")


def check_unknown() -> None:
    """Refuse ``-seepage_*`` options that no solver defines (typos), with a suggestion."""
    names = [k[len(PREFIX):] for k in _petsc_options().getAll() if k.startswith(PREFIX)]
    bad = [n for n in names if n not in OPTIONS]
    if bad:
        parts = []
        for n in bad:
            close = difflib.get_close_matches(n, list(OPTIONS), n=1)
            parts.append(f"-{PREFIX}{n}" + (f" (did you mean -{PREFIX}{close[0]}?)" if close
                                             else ""))
        raise InputError(f"unknown option{'s' if len(bad) > 1 else ''} {', '.join(parts)}; "
                         f"'-help' lists every -{PREFIX}* option")


def check_applicable(integrator: str) -> None:
    """Refuse options set on the command line that the chosen integrator would ignore."""
    for key in _petsc_options().getAll():
        if not key.startswith(PREFIX):
            continue
        opt = OPTIONS.get(key[len(PREFIX):])
        if opt is not None and opt.applies not in ("all", integrator):
            raise InputError(f"{opt.flag} applies to the {opt.applies} integrator only; this run "
                             f"uses the {integrator} one (-{PREFIX}integrator {opt.applies} "
                             f"selects it)")


def describe(current: dict[str, Any] | None = None) -> str:
    """The ``-help`` text of every registered option (name, unit, meaning, valid, default)."""
    current = current or {}
    lines = [f"sphpetsc options (prefix -{PREFIX}; command line wins over the case file):"]
    for section in ("all", "explicit", "implicit"):
        opts = [o for o in OPTIONS.values() if o.applies == section]
        if not opts:
            continue
        title = {"all": "every integrator", "explicit": "explicit integrator",
                 "implicit": "implicit integrator"}[section]
        lines.append(f"  -- {title}")
        for o in sorted(opts, key=lambda o: o.name):
            unit = f" [{o.unit}]" if o.unit else ""
            now = current.get(o.name, o.default)
            lines.append(f"  {o.flag} <{now}>{unit}: {o.meaning}")
            lines.append(f"      valid: {o.valid}")
    lines.append("  ('T' is the case's time unit, that of its permeability)")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# PETSc's own options
# ----------------------------------------------------------------------------------------------
# -ts_type itself is checked by sphpetsc.time.select (which TS types sphpetsc supports)
_TYPE_SUFFIXES = {"ksp_type": "KSP", "pc_type": "PC", "snes_type": "SNES", "ts_type": "TS",
                  "snes_linesearch_type": None}
_LINESEARCH_TYPES = ("basic", "bt", "l2", "cp", "nleqerr", "shell")


def _valid_types(cls_name: str | None) -> list[str]:
    from petsc4py import PETSc

    if cls_name is None:
        return list(_LINESEARCH_TYPES)
    enum = getattr(PETSc, cls_name).Type
    return sorted({v for k, v in vars(enum).items() if not k.startswith("_") and isinstance(v, str)})


def check_petsc_types() -> None:
    """Refuse an unknown ``-*ksp_type/-*pc_type/-*snes_type/-*ts_type`` before PETSc sees it.

    PETSc would stop with an error deep inside ``setFromOptions`` (for the python TS, a
    segmentation fault); this names the option and lists the valid types instead.
    """
    for key, value in _petsc_options().getAll().items():
        for suffix, cls_name in _TYPE_SUFFIXES.items():
            if key == suffix or key.endswith("_" + suffix):
                if key == "ts_type":
                    break
                valid = _valid_types(cls_name)
                if str(value) not in valid:
                    close = difflib.get_close_matches(str(value), valid, n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    raise InputError(f"-{key} {value}: unknown type{hint}; valid: "
                                     f"{', '.join(valid)}")
                break


def unused_petsc_options() -> list[tuple[str, str | None]] | None:
    """Options set but never used by any PETSc object (as ``-options_left`` reports).

    Read with PETSc's ``PetscOptionsLeftGet`` through ctypes; None if that is not possible
    (a statically linked PETSc), in which case the caller falls back to ``-options_left``.
    """
    lib = _libpetsc()
    if lib is None:
        return None
    from petsc4py import PETSc

    int_t = ctypes.c_int64 if PETSc.IntType().itemsize == 8 else ctypes.c_int32
    n = int_t(0)
    names = ctypes.POINTER(ctypes.c_char_p)()
    values = ctypes.POINTER(ctypes.c_char_p)()
    if lib.PetscOptionsLeftGet(None, ctypes.byref(n), ctypes.byref(names), ctypes.byref(values)):
        return None
    out = [(names[i].decode(), values[i].decode() if values[i] is not None else None)
           for i in range(n.value)]
    lib.PetscOptionsLeftRestore(None, ctypes.byref(n), ctypes.byref(names), ctypes.byref(values))
    return out


_LIB = []


def _libpetsc():
    if not _LIB:
        lib = None
        try:
            with open("/proc/self/maps") as f:
                paths = sorted({ln.split()[-1] for ln in f if "libpetsc" in ln and ".so" in ln})
            for path in paths:
                cand = ctypes.CDLL(path)
                if hasattr(cand, "PetscOptionsLeftGet"):
                    lib = cand
                    break
        except OSError:
            lib = None
        _LIB.append(lib)
    return _LIB[0]


def suggest(name: str, known: list[str]) -> str:
    """' (did you mean -x?)' for a misspelt option name, or ''."""
    close = difflib.get_close_matches(name, known, n=1)
    return f" (did you mean -{close[0]}?)" if close else ""


# ----------------------------------------------------------------------------------------------
# the run-level options (the solvers register theirs where they are read)
# ----------------------------------------------------------------------------------------------
register("integrator", str, "explicit", "", "time integrator (the case's default unless given; "
         "-ts_type beuler|cn|theta also select implicit)", choices=("explicit", "implicit"))
register("overwrite", bool, False, "", "replace an earlier run in the output directory (it is "
         "kept in <dir>/previous until this run completes)")
register("restart", str, None, "", "continue the run in this output directory from its last "
         "complete output or interrupt checkpoint (any number of ranks)", valid="a directory")
register("balance_tol", float, 1e-4, "1", "relative water-balance error above which the run "
         "warns and summary.json marks the balance as failed", valid="> 0",
         check=lambda v: 0 < v < math.inf)
register("hdf5", str, "auto", "", "how ranks write run.h5: auto (MPI-IO when h5py has MPI "
         "and there are several ranks), serial (ranks take turns), mpio",
         choices=("auto", "serial", "mpio"))
register("progress", float, 5.0, "s", "wall seconds between progress lines (0: every step)",
         valid=">= 0", check=lambda v: 0 <= v < math.inf)

#: PETSc options users commonly type, for "did you mean" hints on unused options
KNOWN_PETSC = (
    "snes_monitor", "snes_converged_reason", "snes_view", "snes_rtol", "snes_atol",
    "snes_stol", "snes_max_it", "snes_type", "snes_linesearch_type", "snes_linesearch_monitor",
    "snes_mf_operator", "snes_test_jacobian", "ksp_monitor", "ksp_monitor_true_residual",
    "ksp_converged_reason", "ksp_view", "ksp_type", "ksp_rtol", "ksp_atol", "ksp_max_it",
    "ksp_norm_type", "ksp_gmres_restart", "pc_type", "pc_factor_mat_solver_type",
    "pc_hypre_type", "pc_hypre_boomeramg_strong_threshold", "pc_gamg_threshold",
    "pc_gamg_agg_nsmooths", "pc_gamg_type", "pc_asm_overlap", "sub_pc_type", "sub_ksp_type",
    "mg_levels_ksp_type", "mg_levels_pc_type", "log_view", "options_left", "options_view",
    "ts_type", "ts_monitor", "ts_theta_theta", "help", "malloc_debug", "info",
)
