# sphpetsc — two-command set-up:  make setup && make test
SHELL := /bin/bash
PY    := .venv/bin/python
NP    ?= 2

# OpenMPI as root in CI / containers, and more ranks than cores.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
export OMPI_MCA_rmaps_base_oversubscribe := 1
export OMPI_MCA_btl_vader_single_copy_mechanism := none
# keep BLAS single-threaded: MPI ranks already use the cores
export OMP_NUM_THREADS := 1
export OPENBLAS_NUM_THREADS := 1

DEBIAN_PACKAGES := python3-petsc4py python3-mpi4py openmpi-bin python3-scipy python3-h5py python3-h5py-mpi \
                   python3-matplotlib python3-shapely python3-venv python3-pip

.PHONY: setup system venv test test-slow test-fast demo bench bench-large examples 3d lint clean

setup: system venv

system:
	@if command -v apt-get >/dev/null 2>&1; then \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  missing=$$(for p in $(DEBIAN_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	  if [ -n "$$missing" ]; then \
	    echo "installing Debian packages: $$missing"; \
	    $$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q $$missing; \
	  else echo "Debian packages present"; fi; \
	else echo "no apt-get: bring PETSc>=3.18 + petsc4py + mpi4py yourself (see README)"; fi

venv:
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages .venv
	@# Debian's petsc4py is found through the 'petsc' alternative, which only the -dev package sets;
	@# without it, point the venv at the real-scalar build directly.
	@$(PY) -c "import petsc4py" 2>/dev/null || { \
	  d=$$(ls -d /usr/lib/petscdir/petsc3.*/*-real/lib/python3/dist-packages 2>/dev/null | sort -V | tail -n 1); \
	  test -n "$$d" || { echo "petsc4py not found: install python3-petsc4py or see README (HPC route)"; exit 1; }; \
	  echo "$$d" > $$($(PY) -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/debian-petsc4py.pth; }
	@# pin the Debian-built stack so pip never replaces numpy (petsc4py is built against numpy 1.x)
	@$(PY) -c "import numpy, scipy, mpi4py, petsc4py, matplotlib, shapely; \
	  print('\n'.join(f'{m.__name__}=={m.__version__}' for m in (numpy, scipy, mpi4py, petsc4py, matplotlib, shapely)))" \
	  > .venv/constraints.txt
	$(PY) -m pip install -q --no-build-isolation -c .venv/constraints.txt -e '.[test]'
	$(PY) -c "import sphpetsc, petsc4py, numpy; print('sphpetsc', sphpetsc.__version__, 'petsc4py', petsc4py.__version__, 'numpy', numpy.__version__)"

test:
	$(PY) -m pytest -q -rs -m "not slow" tests

# the long validation runs (tests/conftest.py SLOW: 47 s to about 100 s on 2 cores); CI runs both
test-slow:
	$(PY) -m pytest -q -rs -m slow tests

test-fast:
	$(PY) -m pytest -q -m "not mpi and not slow" tests

# the main job on the default embedded case: the paper's Example 1 infiltration column,
# 5 days, on $(NP) ranks; writes out/demo/{run.h5,run.xdmf,probes.csv,summary.json}
demo:
	mpiexec -n $(NP) $(PY) -m mpi4py -m sphpetsc cases/infiltration_1d.py -o out/demo --overwrite

# benchmark and validation scripts (minutes to tens of minutes; they rewrite docs/*.md)
bench:
	$(PY) bench/bench_operators.py
	$(PY) bench/operator_accuracy.py
	$(PY) bench/bench_particles.py
	$(PY) bench/validate_1d.py
	$(PY) bench/accuracy_cost.py
	$(PY) bench/solver_comparison.py
	$(PY) bench/boundaries.py
	$(PY) bench/hydrus_style.py
	$(PY) bench/muskat_reflected.py
	$(PY) bench/time_accuracy.py
	$(PY) bench/steady_direct.py
	$(PY) bench/example3_study.py

# Fig. 15 and the paper's Examples 3-6 run, compared with their FV/FE references and drawn
# (about 65 minutes on 1 core from scratch, 37 of them the explicit Example 3 run; with
# `--runs DIR --reuse` it redraws from completed runs in under a minute): docs/examples.md,
# docs/img/ex3_*.png, ex4_*.png, ex5_*.png, ex6_*.png, fig15.png
examples:
	$(PY) bench/examples.py

# issue 14, the 3D checks so far (about 10 minutes on 1 core): docs/3d.md
3d:
	$(PY) bench/three_d.py

# issue 10 (about 1.7 hours on 2 cores, up to 4e6 particles and ~14 GB): docs/scaling.md,
# docs/memory.md (the gradient Mats held against streamed), docs/newton-cost.md (one Newton
# iteration outside KSP)
bench-large:
	$(PY) bench/large_scale.py
	$(PY) bench/gradient_storage.py --sizes 1e6,4e6 --ranks 2
	$(PY) bench/gradient_storage.py --sizes 2e6 --ranks 1,2 --kinds explicit
	$(PY) bench/newton_cost.py --sizes 1e5,1e6,4e6 --ranks 2

lint:
	$(PY) -m ruff check sphpetsc tests cases bench || true

clean:
	rm -rf out .pytest_cache build *.egg-info
