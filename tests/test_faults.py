"""Faults and bad input: no hang, no silent water loss, clear refusals, safe output, restarts.

Every MPI case runs in an ``mpiexec`` subprocess with a timeout, so a hang fails the test.
Issue 9: each numbered deliverable has its tests here (partition paths, scene validation,
range checks, output safety, checkpoint/restart, options, terminal output).
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from faults import CASES, ROOT, cli, interrupt_after
from mpiutil import MPI_ENV
from sphpetsc.errors import InputError
from sphpetsc.io import load, read_probes
from sphpetsc.scene import Flux, PrescribedHead, Scene, SeepageFace
from sphpetsc.scene.examples import example1_column
from sphpetsc.scene.geometry import Interval
from sphpetsc.scene.materials import Material
from sphpetsc.time import ExplicitSolver, ImplicitSolver

INFIL = CASES / "infiltration_1d.py"
MUSKAT = CASES / "muskat_dam.py"
SCRIPT = ROOT / "tests" / "mpi_scripts" / "partition_scenes.py"


# ----------------------------------------------------------------------------------------------
# 1. no collective mismatch: a rank without particles / a material / a boundary / a probe
# ----------------------------------------------------------------------------------------------
def _partition_run(tmp_path, name, integrator, n, petsc_options=""):
    import os
    import shutil

    env = dict(os.environ)
    env.update(MPI_ENV)
    env["PETSC_OPTIONS"] = petsc_options
    out = tmp_path / f"{name}-{integrator}-{n}.json"
    cmd = [shutil.which("mpiexec"), "-n", str(n), sys.executable, "-m", "mpi4py", str(SCRIPT),
           name, integrator, str(out), str(tmp_path / f"out-{name}-{integrator}-{n}")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.mark.mpi
@pytest.mark.parametrize("integrator", ["explicit", "implicit", "implicit-rtol",
                                        "implicit-steady"])
@pytest.mark.parametrize("name,empty_on", [
    ("two_materials", "rank 0 owns no anisotropic (k_xz != 0) particle on 2 ranks"),
    ("two_particles", "one rank owns no particle on 3 ranks"),
    ("one_sided", "rank 0 owns every boundary, probe and mirror particle on 2 ranks"),
])
def test_partition_without_something_finishes_and_equals_one_rank(tmp_path, name, empty_on,
                                                                   integrator):
    one = _partition_run(tmp_path, name, integrator, 1)
    h1 = np.array(one["h"])
    scale = max(np.abs(h1).max(), 1.0)
    for n in (2, 3):
        r = _partition_run(tmp_path, name, integrator, n)
        assert len(r["per_rank"]) == n
        if name == "two_particles" and n == 3:
            assert 0 in r["per_rank"]  # really a rank without particles
        np.testing.assert_allclose(r["h"], h1, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(r["probes"], one["probes"], rtol=0, atol=1e-12 * scale)
        assert r["steps"] == one["steps"]
        for key in ("storage_change", "net_inflow", "seepage_out", "runoff"):
            assert abs(r["balance"][key] - one["balance"][key]) <= 1e-12 * max(
                1.0, abs(one["balance"][key])), key


@pytest.mark.mpi
@pytest.mark.parametrize("options", [
    "-seepage_scheme consistent", "-seepage_scheme conservative",
    "-seepage_scheme espanol-revenga", "-seepage_averaging harmonic",
    "-seepage_surface_weights scheme", "-seepage_gradient_storage stream"])
def test_empty_rank_with_every_scheme(tmp_path, options):
    """Measured before the fix: consistent and conservative hung on 3 ranks with an empty
    rank (a correction Vec created only where rows had one; a reshape of zero rows). The
    streamed gradient's pair loop is local: an empty rank must still take its halo exchange."""
    one = _partition_run(tmp_path, "two_particles", "explicit", 1, options)
    r = _partition_run(tmp_path, "two_particles", "explicit", 3, options)
    assert 0 in r["per_rank"]
    np.testing.assert_allclose(r["h"], one["h"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["q"], one["q"], rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------------------------
# 2. scene validation before stepping
# ----------------------------------------------------------------------------------------------
def _box(n=6):
    x = (np.arange(n) + 0.5) / n
    X, Z = np.meshgrid(x, x, indexing="ij")
    pts = np.column_stack([X.ravel(), Z.ravel()])
    return pts


def _box_scene(**kw):
    pts = _box()
    args = dict(points=pts, volumes=1 / 36, h=1.3 / 6, initial=lambda x: -x[:, 1],
                output_times=[0.01])
    args.update(kw)
    sc = Scene(**args)
    sc.set_material(0, Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=2))
    return sc


def test_overlapping_boundary_masks_are_refused_with_ids_and_names():
    pts = _box()
    left, top = pts[:, 0] < 0.1, pts[:, 1] > 0.9
    sc = _box_scene(boundaries={"left": left, "top": top})
    sc.add_condition("left", PrescribedHead(H=1.0))
    sc.add_condition("top", SeepageFace())
    corner = int(np.flatnonzero(left & top)[0])
    with pytest.raises(InputError, match=rf"'left' \(prescribed_head\) and 'top' "
                                         rf"\(seepage_face\) share 1 particle\(s\) \(ids {corner}\)"):
        ExplicitSolver(sc)


def test_precedence_resolves_a_shared_corner():
    pts = _box()
    left, top = pts[:, 0] < 0.1, pts[:, 1] > 0.9
    sc = _box_scene(boundaries={"left": left, "top": top}, precedence=("left", "top"))
    sc.add_condition("left", PrescribedHead(H=1.0))
    sc.add_condition("top", SeepageFace())
    sim = ExplicitSolver(sc)
    corner = np.flatnonzero(left & top)
    bc = {name: idx for name, _, idx in sim.pb.bc}
    assert np.isin(corner, bc["left"]).all() and not np.isin(corner, bc["top"]).any()
    assert sim.pb.fixed[corner].all()  # the prescribed head won


def test_two_conditions_on_one_boundary_are_refused():
    sc = _box_scene(boundaries={"top": _box()[:, 1] > 0.9})
    sc.add_condition("top", Flux(q=0.1))
    sc.add_condition("top", SeepageFace())
    with pytest.raises(InputError, match="'top' has 2 conditions"):
        ExplicitSolver(sc)


def test_tiling_error_is_reported():
    s = ExplicitSolver(example1_column(q=0.1, dx=0.05, t_end=0.01, n_out=1)).pb.discretisation
    tiling = s["tiling"]
    # particles every 0.05 m from z = 0 to 3 m, each with volume 0.05: 3.05 m for a 3 m column
    assert tiling["domain_measure"] == 3.0
    assert tiling["volume_sum"] == pytest.approx(3.05, rel=1e-12)
    assert tiling["relative_error"] == pytest.approx(0.05 / 3, rel=1e-9)


def test_tiling_warning_reaches_summary():
    sim = ExplicitSolver(example1_column(q=0.1, dx=0.05, t_end=0.01, n_out=1))
    s = sim.run(None)
    assert any("+1.67 %" in w for w in s["warnings"]), s["warnings"]


def test_particle_outside_the_domain_without_condition_is_refused():
    z = np.r_[np.linspace(0, 1, 11), 1.5]
    sc = Scene(points=z[:, None], volumes=0.1, h=0.13, boundaries={"bottom": z < 0.05},
               initial=lambda x: -x[:, 0], output_times=[0.01], domain=Interval(0.0, 1.0))
    sc.set_material(0, Material(soil=None, k_sat=1.0, porosity=0.3, storage=1e-2, dim=1))
    sc.add_condition("bottom", PrescribedHead(H=0.0))
    with pytest.raises(InputError, match=r"1 particle\(s\) lie outside .*id 11 at \[1.5\] "
                                         r"\(0.5 m outside\)"):
        ExplicitSolver(sc)


@pytest.mark.parametrize("cond,match", [
    (Flux(q=float("inf")), "q = inf must be finite"),
    (Flux(q=0.1, h_min=1.0), "h_min = 1.0 must be below h_max"),
    (PrescribedHead(H=float("nan")), "H = nan must be finite"),
    (SeepageFace(h_max=float("inf")), "h_max = inf must be finite"),
])
def test_non_finite_condition_values_are_refused(cond, match):
    sc = _box_scene(boundaries={"top": _box()[:, 1] > 0.9})
    sc.add_condition("top", cond)
    with pytest.raises(InputError, match=match):
        ExplicitSolver(sc)


def test_time_dependent_flux_that_turns_infinite_is_refused_when_it_does():
    sc = example1_column(q=lambda t: 0.1 if t < 0.005 else float("inf"), dx=0.05, t_end=0.01,
                         n_out=1)
    with pytest.raises(InputError, match=r"flux on 'top': q\(0.005.*\) = inf is not finite"):
        ExplicitSolver(sc).run(None)


@pytest.mark.parametrize("change,match", [
    (dict(initial=lambda x: np.full(len(x), np.nan)), "initial condition gives h = nan"),
    (dict(output_times=[0.01, np.inf]), "output times must be finite"),
    (dict(output_times=[0.0]), "last output time"),
])
def test_bad_initial_state_and_times_are_refused(change, match):
    sc = _box_scene(**change)
    with pytest.raises(InputError, match=match):
        ExplicitSolver(sc).run(None)


# ----------------------------------------------------------------------------------------------
# 2. range checks of values and options: one line, no traceback, exit code 2
# ----------------------------------------------------------------------------------------------
REFUSED = [
    ([INFIL, "--dx", "0"], "--dx 0: must be > 0"),
    ([INFIL, "--dx", "nan"], "--dx nan: must be finite"),
    ([INFIL, "--dx", "5"], "--dx 5: must be <= 0.3"),
    ([INFIL, "--t-end", "inf"], "--t-end inf: must be finite"),
    ([INFIL, "--n-out", "-3"], "--n-out -3: must be >= 1"),
    ([INFIL, "--q", "inf"], "--q inf: must be finite"),
    ([INFIL, "-seepage_cfl", "0"], "-seepage_cfl 0: out of range"),
    ([INFIL, "-seepage_cfl", "-0.1"], "-seepage_cfl -0.1: out of range"),
    ([INFIL, "-seepage_integrator", "implicit", "-seepage_dt0", "-1"], "-seepage_dt0 -1"),
    ([INFIL, "-ts_type", "bogus"], "-ts_type bogus: not an integrator"),
    ([INFIL, "-snes_monitr"], None),  # not refused: reported as unused (see below)
    ([INFIL, "-seepage_cfll", "0.2"], "did you mean -seepage_cfl"),
    ([INFIL, "-seepage_integrator", "explicit", "-ts_type", "cn"], "contradicts -ts_type cn"),
    ([INFIL, "-ts_type", "cn", "-seepage_theta", "1"], "-seepage_theta 1.0 contradicts"),
    ([INFIL, "-seepage_integrator", "implicit", "-seepage_cfl", "0.2"], "explicit integrator only"),
    ([INFIL, "-seepage_method", "newton"], "implicit integrator only"),
    ([INFIL, "-seepage_integrator", "implicit", "-ksp_type", "gmress"], "did you mean 'gmres'"),
    ([INFIL, "-seepage_integrator", "implicit", "-pc_type", "amg"], "-pc_type amg: unknown type"),
    ([INFIL, "-seepage_scheme", "lian"], "-seepage_scheme lian: unknown value"),
    ([INFIL, "-seepage_balance_tol", "0"], "-seepage_balance_tol 0: out of range"),
    ([INFIL, "--scheme", "bogus"], "--scheme 'bogus': valid values are"),
    ([INFIL, "--bogus", "1"], "unrecognized arguments: --bogus"),
    ([CASES / "no_such_case.py"], "not found"),
    ([MUSKAT, "--h2", "4"], "--h2 4: must be < 3.22"),
    ([MUSKAT, "--particles", "hex"], "--particles 'hex': valid values are lattice | voronoi"),
]


@pytest.mark.parametrize("args,match", [r for r in REFUSED if r[1] is not None],
                         ids=lambda a: " ".join(map(str, a)).replace(str(CASES) + "/", "")
                         if isinstance(a, list) else None)
def test_bad_values_are_refused_in_one_line(tmp_path, args, match):
    p = cli([*args, "-o", tmp_path / "out"])
    assert p.returncode == 2, p.stdout[-1500:] + p.stderr[-1500:]
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("sphpetsc: error: "), p.stderr
    assert match in lines[0], lines[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.mpi
def test_refusal_on_two_ranks_is_one_line_and_no_abort(tmp_path):
    p = cli([INFIL, "--dx", "0", "-o", tmp_path / "out"], n=2)
    assert p.returncode == 2
    mine = [ln for ln in p.stderr.splitlines() if ln.startswith("sphpetsc")]
    assert mine == ["sphpetsc: error: --dx 0: must be > 0 (particle spacing, m)"]
    assert "MPI_ABORT" not in p.stderr and "Traceback" not in p.stderr


# ----------------------------------------------------------------------------------------------
# 2. the water balance is checked at the end of every run
# ----------------------------------------------------------------------------------------------
def test_balance_above_tolerance_is_loud_and_marked(tmp_path):
    p = cli([INFIL, "--dx", "0.05", "--t-end", "0.2", "--n-out", "1", "-o", tmp_path / "o"])
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    # the explicit h-form update (eq. 62) loses water at O(dt): measured 2.9e-3 here
    assert s["water_balance_error"] > 1e-4 and s["water_balance_ok"] is False
    assert "WARNING sphpetsc: water balance error" in p.stderr
    p = cli([INFIL, "--dx", "0.05", "--t-end", "0.2", "--n-out", "1", "-o", tmp_path / "o2",
             "-seepage_balance_tol", "0.1"])
    s = json.loads((tmp_path / "o2" / "summary.json").read_text())
    assert s["water_balance_ok"] is True and "water balance error" not in p.stderr


def test_overlapping_masks_cannot_lose_water_silently():
    """The issue's case: overlapping masks gave a balance error of 0.997 and exit 0."""
    sc = example1_column(q=0.1, dx=0.05, t_end=0.1, n_out=1)
    sc.boundaries["top2"] = sc.boundaries["top"].copy()
    sc.add_condition("top2", SeepageFace())
    with pytest.raises(InputError, match="share 1 particle"):
        ExplicitSolver(sc)


# ----------------------------------------------------------------------------------------------
# 3. output safety
# ----------------------------------------------------------------------------------------------
SHORT = ["--dx", "0.05", "--t-end", "0.1", "--n-out", "2", "-seepage_balance_tol", "1"]


def test_a_used_directory_is_refused_and_left_alone(tmp_path):
    out = tmp_path / "o"
    assert cli([INFIL, *SHORT, "-o", out]).returncode == 0
    before = (out / "summary.json").read_text()
    p = cli([INFIL, *SHORT, "--q", "0.2", "-o", out])
    assert p.returncode == 2 and "holds an earlier run" in p.stderr and "--overwrite" in p.stderr
    assert (out / "summary.json").read_text() == before


def test_overwrite_replaces_every_file_of_the_earlier_run(tmp_path):
    out = tmp_path / "o"
    assert cli([MUSKAT, "--dx", "0.18", "--t-end", "0.02", "--out-every", "0.01",
                "-seepage_balance_tol", "1", "-o", out]).returncode == 0
    (out / "notes.txt").write_text("mine")
    p = cli([INFIL, *SHORT, "--overwrite", "-o", out])
    assert p.returncode == 0, p.stderr
    assert load(out).summary["case"] == "infiltration_1d"
    header = (out / "probes.csv").read_text().splitlines()[0]
    assert "surface" in header and "@" in header  # the probes of this case, not the dam's
    assert not (out / "previous").exists() and not (out / "notes.txt").exists()


def test_a_failed_overwrite_keeps_the_complete_earlier_run(tmp_path):
    out = tmp_path / "o"
    assert cli([INFIL, *SHORT, "-o", out]).returncode == 0
    earlier = (out / "summary.json").read_text()
    # a run that fails: the implicit solver may not cut its step at all
    p = cli([INFIL, "--dx", "0.05", "--t-end", "0.5", "--n-out", "2", "--overwrite", "-o", out,
             "-seepage_integrator", "implicit", "-seepage_dt0", "0.5", "-seepage_max_retries",
             "0", "-snes_max_it", "1", "-seepage_balance_tol", "1"])
    assert p.returncode == 3 and "solver failed" in p.stderr, p.stderr
    assert "DIVERGED_" in p.stderr  # the SNES reason by name
    assert (out / "previous" / "summary.json").read_text() == earlier  # never removed
    failed = load(out)
    assert failed.status == "failed" and failed.times.tolist() == [0.0]  # what it wrote
    assert "kept in" in failed.summary["error"]


def test_a_second_run_into_a_busy_directory_is_refused(tmp_path):
    out = tmp_path / "o"
    args = [INFIL, "--dx", "0.02", "--t-end", "2", "--n-out", "2", "-o", out,
            "-seepage_progress", "0"]
    holder = {}

    def second(line):
        if "steps" in line and "second" not in holder:
            holder["second"] = cli([INFIL, *SHORT, "--overwrite", "-o", out])
            return True
        return False

    rc, _, _ = interrupt_after(args, when=second)
    p = holder["second"]
    assert p.returncode == 2 and "in use by another run" in p.stderr, p.stderr
    assert rc == 130 and load(out).status == "interrupted"


def test_a_stale_lock_is_taken_over(tmp_path):
    out = tmp_path / "o"
    rc, _, _ = interrupt_after([INFIL, "--dx", "0.02", "--t-end", "2", "-o", out,
                                "-seepage_progress", "0"], when=lambda ln: "steps" in ln,
                               sig=signal.SIGKILL)
    assert (out / ".sphpetsc.lock").exists()  # its process is gone
    p = cli([INFIL, *SHORT, "--overwrite", "-o", out])
    assert p.returncode == 0, p.stderr
    assert "stale lock" in p.stderr and not (out / ".sphpetsc.lock").exists()


def test_default_output_directory_is_out_case_and_printed(tmp_path):
    p = cli([INFIL, *SHORT], cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "writing out/infiltration_1d" in p.stdout
    assert (tmp_path / "out" / "infiltration_1d" / "run.h5").is_file()


# ----------------------------------------------------------------------------------------------
# 4. checkpoint and restart
# ----------------------------------------------------------------------------------------------
def _steps_at_least(k):
    pat = re.compile(r"steps ([\d,]+)")

    def when(line):
        m = pat.search(line)
        return bool(m) and int(m.group(1).replace(",", "")) >= k
    return when


def _time_at_least(x):
    pat = re.compile(r"  t = ([0-9.eE+-]+) / ")

    def when(line):
        m = pat.search(line)
        return bool(m) and float(m.group(1)) >= x
    return when


def _same_run(a, b, atol):
    ra, rb = load(a), load(b)
    assert rb.status == "completed" and np.array_equal(ra.times, rb.times)
    for t in ra.times:
        for name in ("h", "H", "Sr", "q"):
            np.testing.assert_allclose(rb.field(name, t), ra.field(name, t), rtol=0, atol=atol)
    return ra, rb


def test_sigint_writes_a_checkpoint_and_restart_matches_explicit(tmp_path):
    args = [INFIL, "--dx", "0.05", "--t-end", "0.3", "--n-out", "3", "-seepage_progress", "0",
            "-seepage_balance_tol", "1"]
    assert cli([*args, "-o", tmp_path / "full"]).returncode == 0
    rc, out, _ = interrupt_after([*args, "-o", tmp_path / "cut"], when=_steps_at_least(700))
    assert rc == 130 and "continue with" in out + _
    cut = load(tmp_path / "cut")
    assert cut.status == "interrupted" and cut.interrupt_time is not None
    assert cut.summary["t_final"] < 0.3
    p = cli([*args, "-seepage_restart", tmp_path / "cut"])
    assert p.returncode == 0, p.stderr
    ra, rb = _same_run(tmp_path / "full", tmp_path / "cut", atol=1e-12)
    assert rb.summary["steps"] == ra.summary["steps"]
    assert rb.summary["restarted_from"]["time"] == pytest.approx(cut.interrupt_time)
    assert read_probes(tmp_path / "cut" / "probes.csv")["surface"].tolist() == \
        read_probes(tmp_path / "full" / "probes.csv")["surface"].tolist()


@pytest.mark.mpi
def test_killed_implicit_run_restarts_from_last_output_on_two_ranks(tmp_path):
    args = [MUSKAT, "--dx", "0.09", "--t-end", "0.4", "--out-every", "0.1",
            "-seepage_integrator", "implicit", "-seepage_progress", "0"]
    assert cli([*args, "-o", tmp_path / "full"], n=2).returncode == 0
    # SIGKILL: no checkpoint, no summary; the last complete output is the restart point
    interrupt_after([*args, "-o", tmp_path / "cut"], n=2, when=_time_at_least(0.25),
                    sig=signal.SIGKILL)
    cut = load(tmp_path / "cut")
    assert cut.status == "running" and 0.0 < cut.times[-1] < 0.4
    p = cli([*args, "-seepage_restart", tmp_path / "cut"], n=2)
    assert p.returncode == 0, p.stderr
    ra, rb = _same_run(tmp_path / "full", tmp_path / "cut", atol=1e-12)
    for key in ("steps", "rejected_steps", "nonlinear_iterations"):
        assert rb.summary[key] == ra.summary[key], key
    assert rb.summary["water_balance_error"] == pytest.approx(ra.summary["water_balance_error"],
                                                              rel=1e-6)


@pytest.mark.mpi
def test_restart_on_another_number_of_ranks(tmp_path):
    """2 ranks -> 3 ranks, implicit Crank-Nicolson with fixed steps (the step sequence then
    does not depend on iteration counts): the answer agrees to the solver tolerance."""
    args = [INFIL, "--dx", "0.01", "--t-end", "2", "--n-out", "4", "-ts_type", "cn",
            "-seepage_dt0", "0.005", "-seepage_dt_max", "0.005", "-seepage_progress", "0",
            "-seepage_balance_tol", "1"]
    assert cli([*args, "-o", tmp_path / "full"], n=2).returncode == 0
    # under mpiexec SIGUSR1 is the graceful stop: OpenMPI forwards it to every rank (SIGINT
    # to mpiexec becomes SIGTERM then SIGKILL one second later, odls_base_sigkill_timeout)
    rc, _, _ = interrupt_after([*args, "-o", tmp_path / "cut"], n=2, when=_steps_at_least(30),
                               sig=signal.SIGUSR1)
    assert rc == 130
    assert load(tmp_path / "cut").status == "interrupted"
    p = cli([*args, "-seepage_restart", tmp_path / "cut"], n=3)
    assert p.returncode == 0, p.stderr
    ra, rb = _same_run(tmp_path / "full", tmp_path / "cut", atol=1e-8)
    assert rb.summary["n_ranks"] == 3 and rb.summary["steps"] == ra.summary["steps"]


def test_restart_with_other_parameters_is_refused(tmp_path):
    args = [INFIL, *SHORT, "-o", tmp_path / "o"]
    assert cli(args).returncode == 0
    p = cli([INFIL, *SHORT, "--q", "0.3", "-seepage_restart", tmp_path / "o"])
    assert p.returncode == 2 and "different settings" in p.stderr and "case_parameters" in p.stderr
    p = cli([INFIL, *SHORT, "-seepage_scheme", "espanol-revenga", "-seepage_restart",
             tmp_path / "o"])
    assert p.returncode == 2 and "scheme" in p.stderr


# ----------------------------------------------------------------------------------------------
# 5. options honoured or refused
# ----------------------------------------------------------------------------------------------
def test_ts_type_cn_and_theta_are_honoured_with_the_implicit_integrator(tmp_path):
    base = [INFIL, *SHORT, "-seepage_integrator", "implicit"]
    p = cli([*base, "-ts_type", "cn", "-o", tmp_path / "cn"])
    assert p.returncode == 0, p.stderr
    assert load(tmp_path / "cn").summary["integrator"] == "theta(0.5)"
    p = cli([*base, "-ts_type", "theta", "-ts_theta_theta", "0.7", "-o", tmp_path / "th"])
    assert p.returncode == 0, p.stderr
    assert load(tmp_path / "th").summary["integrator"] == "theta(0.7)"


def test_unused_and_misspelt_petsc_options_are_reported(tmp_path):
    p = cli([INFIL, *SHORT, "-snes_monitr", "-o", tmp_path / "o"])
    assert p.returncode == 0, p.stderr
    s = load(tmp_path / "o").summary
    assert any(u.startswith("-snes_monitr") and "did you mean -snes_monitor" in u
               for u in s["unused_options"]), s["unused_options"]
    assert "unused PETSc options: -snes_monitr" in p.stdout


# ----------------------------------------------------------------------------------------------
# 6. terminal, files
# ----------------------------------------------------------------------------------------------
def test_terminal_progress_summary_t0_output_and_units(tmp_path):
    p = cli([INFIL, "--dx", "0.02", "--t-end", "1", "--n-out", "2", "-seepage_progress", "0.2",
             "-o", tmp_path / "o"])
    assert p.returncode == 0, p.stderr
    progress = [ln for ln in p.stdout.splitlines() if "ETA" in ln]
    assert progress and re.search(r"\d+\.\d %  t = ", progress[0])
    assert "run completed" in p.stdout and "water balance" in p.stdout
    assert f"output       {tmp_path / 'o'}" in p.stdout
    # 0.02 m needs ~50,000 explicit steps per day: the run suggests the implicit integrator
    assert "-seepage_integrator implicit" in p.stderr
    r = load(tmp_path / "o")
    assert r.times[0] == 0.0  # the initial state is an output
    assert r.unit("h") == "m" and r.unit("k") == "m/day" and r.unit("q") == "m/day"
    assert r.unit("points") == "m" and r.unit("volume") == "m^1"
    with h5py.File(tmp_path / "o" / "run.h5") as f:
        assert f["times"].attrs["unit"] == "day"
    header = (tmp_path / "o" / "probes.csv").read_text().splitlines()[0].split(",")
    assert header == ["time [day]", "h [m] @ surface (z=3)", "h [m] @ mid (z=1.5)"]


def test_help_gives_units_and_valid_values():
    p = cli([INFIL, "-help"])
    assert p.returncode == 0, p.stderr
    assert "--dx VALUE" in p.stdout and "particle spacing [m]" in p.stdout
    assert "-seepage_cfl <0.1> [1]" in p.stdout and "valid: 0 < value < 0.5" in p.stdout
    assert "-seepage_dt0" in p.stdout and "[T]" in p.stdout


def test_implicit_direct_use_records_failure_status(tmp_path):
    sc = example1_column(q=0.1, dx=0.05, t_end=0.5, n_out=1)
    sim = ImplicitSolver(sc, dt0=0.5)
    sim.max_retries = 0
    from petsc4py import PETSc

    opts = PETSc.Options()
    opts["snes_max_it"] = "1"
    try:
        sim.snes.setFromOptions()
        with pytest.raises(Exception, match="failed 1 times"):
            sim.run(tmp_path / "o")
    finally:
        del opts["snes_max_it"]
    r = load(tmp_path / "o")
    assert r.status == "failed" and not r.complete and not (tmp_path / "o" / ".sphpetsc.lock").exists()


def test_restart_of_a_completed_run_is_refused(tmp_path):
    assert cli([INFIL, *SHORT, "-o", tmp_path / "o"]).returncode == 0
    p = cli([INFIL, *SHORT, "-seepage_restart", tmp_path / "o"])
    assert p.returncode == 2 and "has completed: there is nothing to continue" in p.stderr


def test_a_collapsing_implicit_step_stops_instead_of_looping(tmp_path):
    p = cli([INFIL, *SHORT, "-seepage_integrator", "implicit", "-seepage_dt0", "1e-4",
             "-seepage_dt_min", "1e-3", "-o", tmp_path / "o"])
    assert p.returncode == 3 and "stalled" in p.stderr, p.stderr
    assert load(tmp_path / "o").status == "failed"


@pytest.mark.parametrize("dx", [0.03, 0.035])
def test_any_spacing_tags_every_face(dx):
    """Issue 11: a spacing that does not divide the dam (H1 = 3.22 m) used to leave the top
    row 0.025 m below the crest, outside the tag width, and the case was refused ("no
    particle on crest"); the lattice now fits the rectangle, so every face is tagged and
    the cells tile the dam."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("muskat_case", MUSKAT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    pset = mod.muskat_particles("lattice", dx=dx)
    masks = mod.muskat_boundaries(pset, 0.48)
    assert all(m.any() for m in masks.values()), {k: int(m.sum()) for k, m in masks.items()}
    assert abs(pset.volumes.sum() - mod.LENGTH * mod.H1) < 1e-9
    z = pset.points[:, 1]
    assert abs(z.max() + 0.5 * np.sqrt(pset.volumes[0]) - mod.H1) < 0.01 * dx
