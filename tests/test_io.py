"""Tests of sphpetsc.io: HDF5/XDMF run output, the reader, probes and summary.json."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import meshio
import numpy as np
import pytest
from mpi4py import MPI

from sphpetsc import io
from sphpetsc.io.blocks import block_starts
from sphpetsc.io.common import INTERRUPT_GROUP, RESTART_GROUP

SCRIPT = Path(__file__).parent / "mpi_scripts" / "io_write.py"
_spec = importlib.util.spec_from_file_location("io_write", SCRIPT)
io_write = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(io_write)

XDMF_NUMPY = {
    ("Float", "8"): "f8",
    ("Float", "4"): "f4",
    ("Int", "8"): "i8",
    ("Int", "4"): "i4",
    ("Int", "2"): "i2",
    ("Char", "1"): "i1",
    ("UChar", "1"): "u1",
}


def random_run(rng: np.random.Generator, n: int, d: int) -> dict:
    """Static data (in gid order) and three output times of random fields."""
    return {
        "points": rng.random((n, d)),
        "volumes": rng.uniform(0.1, 1.0, n),
        "region": rng.integers(0, 4, n),
        "times": [0.0, 0.25, 3.0],
        "fields": [
            {
                "h": rng.normal(size=n),
                "H": rng.normal(size=n),
                "Sr": rng.random(n),
                "k": rng.random(n),
                "q": rng.normal(size=(n, d)),
                "bc_state": rng.integers(0, 3, n).astype(np.int8),
            }
            for _ in range(3)
        ],
    }


def write_serial(outdir: Path, run: dict, gid: np.ndarray, *, close: bool = True) -> io.RunWriter:
    """Write ``run`` on one rank, the particles in the (shuffled) order ``gid``."""
    writer = io.RunWriter(
        MPI.COMM_SELF,
        outdir,
        gid=gid,
        points=run["points"][gid],
        volumes=run["volumes"][gid],
        region=run["region"][gid],
        time_unit="s",
    )
    for time, fields in zip(run["times"], run["fields"]):
        writer.write(time, {name: value[gid] for name, value in fields.items()})
    if close:
        writer.close({"wall_time": 1.5, "steps": 12, "water_balance_error": np.float64(1e-12)})
    return writer


@pytest.fixture
def serial_run(tmp_path: Path) -> tuple[Path, dict]:
    rng = np.random.default_rng(3)
    run = random_run(rng, 300, 2)
    write_serial(tmp_path / "out", run, rng.permutation(300))
    return tmp_path / "out", run


# ----------------------------------------------------------------------------------------------
# serial round trip and reader errors
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("d", [1, 2, 3])
def test_round_trip_in_gid_order(tmp_path: Path, d: int) -> None:
    rng = np.random.default_rng(d)
    run = random_run(rng, 200, d)
    write_serial(tmp_path, run, rng.permutation(200))
    out = io.load(tmp_path)
    assert np.array_equal(out.times, run["times"])
    assert np.array_equal(out.points, run["points"])
    assert np.array_equal(out.volumes, run["volumes"])
    assert np.array_equal(out.region, run["region"])
    for time, fields in zip(run["times"], run["fields"]):
        for name, value in fields.items():
            read = out.field(name, time)
            assert read.dtype == value.dtype and np.array_equal(read, value), name
    assert set(out.field_names) == {"h", "H", "Sr", "k", "q", "bc_state"}
    assert out.complete and out.time_unit == "s"


def test_summary_has_caller_and_writer_keys(serial_run: tuple[Path, dict]) -> None:
    outdir, _ = serial_run
    summary = io.load(outdir).summary
    assert summary == json.loads((outdir / io.SUMMARY_NAME).read_text())
    assert summary["wall_time"] == 1.5 and summary["steps"] == 12
    assert summary["water_balance_error"] == 1e-12
    assert summary["time_unit"] == "s"
    assert summary["n_particles"] == 300 and summary["n_ranks"] == 1 and summary["dim"] == 2
    assert summary["output_times"] == [0.0, 0.25, 3.0] and summary["n_outputs"] == 3
    assert summary["fields"] == sorted(["h", "H", "Sr", "k", "q", "bc_state"])


def test_time_matches_to_relative_tolerance(serial_run: tuple[Path, dict]) -> None:
    outdir, run = serial_run
    out = io.load(outdir)
    assert np.array_equal(out.field("h", 0.25 * (1 + 1e-12)), run["fields"][1]["h"])
    assert np.array_equal(out.field("h", 1e-14), run["fields"][0]["h"])
    assert out.time_index(3.0) == 2


def test_bad_time_or_name_lists_valid_ones(serial_run: tuple[Path, dict]) -> None:
    out = io.load(serial_run[0])
    with pytest.raises(KeyError, match=r"valid times \(s\): \[0\.0, 0\.25, 3\.0\]"):
        out.field("h", 0.26)
    with pytest.raises(KeyError, match=r"valid names: \[.*'Sr'.*'q'.*\]"):
        out.field("S_r", 0.25)
    with pytest.raises(KeyError, match="valid names"):
        out.static("soil")


def test_load_rejects_non_output_dir(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="not a sphpetsc output dir"):
        io.load(tmp_path)


def test_extra_static_and_region_names(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    gid = rng.permutation(40)
    soil = np.arange(40) % 3
    writer = io.RunWriter(
        MPI.COMM_SELF,
        tmp_path,
        gid=gid,
        points=rng.random((40, 2)),
        volumes=np.ones(40),
        region=np.zeros(40, dtype=int),
        time_unit="d",
        extra_static={"soil": soil[gid]},
        region_names={0: "dam"},
    )
    writer.write(1.0, {"h": np.zeros(40)})
    writer.close()
    out = io.load(tmp_path)
    assert np.array_equal(out.static("soil"), soil)
    assert out.region_names == {0: "dam"}
    assert out.summary["time_unit"] == "d"


# ----------------------------------------------------------------------------------------------
# writer input checks
# ----------------------------------------------------------------------------------------------
def test_writer_rejects_bad_input(tmp_path: Path) -> None:
    n = 10
    common = dict(points=np.zeros((n, 2)), volumes=np.ones(n), region=np.zeros(n, int))
    with pytest.raises(ValueError, match="not a permutation"):
        io.RunWriter(MPI.COMM_SELF, tmp_path, gid=np.arange(1, n + 1), time_unit="s", **common)
    with pytest.raises(ValueError, match="reserved"):
        io.RunWriter(
            MPI.COMM_SELF,
            tmp_path,
            gid=np.arange(n),
            time_unit="s",
            extra_static={"gid": np.zeros(n)},
            **common,
        )
    writer = io.RunWriter(MPI.COMM_SELF, tmp_path, gid=np.arange(n), time_unit="s", **common)
    with pytest.raises(ValueError, match=r"expected \(10,\)"):
        writer.write(0.0, {"h": np.zeros(n - 1)})
    with pytest.raises(ValueError, match="not an identifier"):
        writer.write(0.0, {"h/x": np.zeros(n)})
    writer.write(1.0, {"h": np.zeros(n)})
    with pytest.raises(ValueError, match="not after the previous"):
        writer.write(1.0, {"h": np.zeros(n)})
    with pytest.raises(ValueError, match="time_unit"):
        writer.close({"time_unit": "h"})
    writer.close()
    with pytest.raises(RuntimeError, match="closed"):
        writer.write(2.0, {"h": np.zeros(n)})


# ----------------------------------------------------------------------------------------------
# XDMF
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("d", [1, 2, 3])
def test_xdmf_references_existing_datasets(tmp_path: Path, d: int) -> None:
    rng = np.random.default_rng(10 + d)
    run = random_run(rng, 120, d)
    write_serial(tmp_path, run, rng.permutation(120))
    root = ET.parse(tmp_path / io.XDMF_NAME).getroot()
    collection = root.find("Domain/Grid[@CollectionType='Temporal']")
    grids = collection.findall("Grid")
    assert [float(g.find("Time").get("Value")) for g in grids] == run["times"]
    for grid in grids:
        assert grid.find("Topology").get("TopologyType") == "Polyvertex"
        assert grid.find("Geometry").get("GeometryType") == ("XYZ" if d == 3 else "XY")
        names = {a.get("Name") for a in grid.findall("Attribute")}
        assert names == {"gid", "volume", "region", "h", "H", "Sr", "k", "q", "bc_state"}
    items = root.iter("DataItem")
    with h5py.File(tmp_path / io.HDF5_NAME, "r") as f:
        for item in items:
            filename, path = item.text.split(":")
            assert filename == io.HDF5_NAME
            shape = tuple(int(n) for n in item.get("Dimensions").split())
            assert f[path].shape == shape, path
            dtype = XDMF_NUMPY[item.get("NumberType"), item.get("Precision")]
            assert f[path].dtype == np.dtype(dtype), path


def test_meshio_reads_the_xdmf(serial_run: tuple[Path, dict]) -> None:
    outdir, run = serial_run
    out = io.load(outdir)
    with meshio.xdmf.TimeSeriesReader(outdir / io.XDMF_NAME) as reader:
        points, cells = reader.read_points_cells()
        assert cells[0].type == "vertex" and cells[0].data.shape == (300, 1)
        assert reader.num_steps == 3
        for k in range(reader.num_steps):
            time, point_data, _ = reader.read_data(k)
            assert time == run["times"][k]
            order = np.argsort(point_data["gid"])  # meshio sees the file (rank) order
            assert np.array_equal(points[order], out.points)
            assert np.array_equal(point_data["q"][order], run["fields"][k]["q"])


def test_write_vtu_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    points, h = rng.random((30, 2)), rng.random(30)
    io.write_vtu(tmp_path / "snap.vtu", points, {"h": h})
    mesh = meshio.read(tmp_path / "snap.vtu")
    assert np.array_equal(mesh.points[:, :2], points) and np.all(mesh.points[:, 2] == 0)
    assert np.array_equal(mesh.point_data["h"], h)


# ----------------------------------------------------------------------------------------------
# crash robustness
# ----------------------------------------------------------------------------------------------
def test_last_good_output_kept_after_crash(tmp_path: Path) -> None:
    rng = np.random.default_rng(8)
    run = random_run(rng, 100, 2)
    gid = rng.permutation(100)
    write_serial(tmp_path, run, gid)  # an earlier, complete run in the same directory
    run["times"], run["fields"] = run["times"][:2], run["fields"][:2]
    write_serial(tmp_path, run, gid, close=False)  # never closed: the run "died"
    # ... and died inside the third write, after rank 0 created the step, before the commit
    with h5py.File(tmp_path / io.HDF5_NAME, "a") as f:
        f.create_group("steps/000002").create_dataset("h", data=np.zeros(50))
    out = io.load(tmp_path)
    assert np.array_equal(out.times, [0.0, 0.25])
    assert np.array_equal(out.field("H", 0.25), run["fields"][1]["H"])
    assert out.summary == {} and not out.complete  # the old summary.json was removed
    grids = ET.parse(tmp_path / io.XDMF_NAME).getroot().findall("Domain/Grid/Grid")
    assert len(grids) == 2


# ----------------------------------------------------------------------------------------------
# probes (serial; the MPI variant is below)
# ----------------------------------------------------------------------------------------------
def brute_force_probe_gids(points: np.ndarray, probes: np.ndarray) -> np.ndarray:
    """Nearest particle of each probe, ties to the smallest gid (points in gid order)."""
    nearest = []
    for probe in probes:
        distance = np.sqrt(((points - probe) ** 2).sum(axis=1))
        nearest.append(np.flatnonzero(distance == distance.min()).min())
    return np.array(nearest)


def test_probe_writer_serial(tmp_path: Path) -> None:
    case = io_write.make_case()
    gid = np.random.default_rng(0).permutation(case["points"].shape[0])
    points = case["points"][gid]
    probes = io.ProbeWriter(
        MPI.COMM_SELF,
        tmp_path / "p.csv",
        io_write.PROBE_NAMES,
        io_write.PROBE_POINTS,
        points=points,
        gid=gid,
    )
    expected = brute_force_probe_gids(case["points"], io_write.PROBE_POINTS)
    assert np.array_equal(probes.location.gid, expected)
    for time, fields in zip(io_write.TIMES, case["fields"]):
        probes.write(time, fields["H"][gid])
    table = io.read_probes(tmp_path / "p.csv")
    assert list(table) == ["time", *io_write.PROBE_NAMES]
    assert np.array_equal(table["time"], io_write.TIMES)
    for column, name in enumerate(io_write.PROBE_NAMES):
        truth = [fields["H"][expected[column]] for fields in case["fields"]]
        assert np.array_equal(table[name], truth), name


@pytest.mark.parametrize(
    ("gid", "expected"), [([0, 1, 2], [10.0, 20.0]), ([2, 1, 0], [20.0, 30.0])]
)
def test_probe_tie_goes_to_smallest_gid(gid: list[int], expected: list[float]) -> None:
    points = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    values = np.array([10.0, 20.0, 30.0])
    probes = [[0.5, 0.0], [1.5, 0.0]]  # each half-way between two particles
    got = io.nearest_values(MPI.COMM_SELF, points, values, probes, gid=np.array(gid))
    assert np.array_equal(got, expected)


# ----------------------------------------------------------------------------------------------
# MPI: 3 ranks write the same file content as 1 rank
# ----------------------------------------------------------------------------------------------
def mpiexec(n: int, *args: str | os.PathLike[str]) -> None:
    """Run the io_write script under mpiexec with a clean MPI environment."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "OPAL_"))}
    env.update(
        OMPI_ALLOW_RUN_AS_ROOT="1",
        OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1",
        OMPI_MCA_rmaps_base_oversubscribe="1",
        OMPI_MCA_btl_vader_single_copy_mechanism="none",
        OMP_NUM_THREADS="1",
    )
    command = ["mpiexec", "-n", str(n), sys.executable, "-m", "mpi4py", str(SCRIPT)]
    command += [str(arg) for arg in args]
    result = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.fixture(scope="module")
def one_rank_output(tmp_path_factory: pytest.TempPathFactory) -> Path:
    outdir = tmp_path_factory.mktemp("io") / "n1"
    mpiexec(1, outdir)
    return outdir


@pytest.mark.mpi
@pytest.mark.parametrize("empty_rank", [False, True], ids=["uneven", "empty-rank"])
def test_three_ranks_match_one_rank(
    tmp_path: Path, one_rank_output: Path, empty_rank: bool
) -> None:
    mpiexec(3, tmp_path, *(["--empty-rank"] if empty_rank else []))
    case = io_write.make_case()
    serial, parallel = io.load(one_rank_output), io.load(tmp_path)
    with h5py.File(tmp_path / io.HDF5_NAME, "r") as f3, \
            h5py.File(one_rank_output / io.HDF5_NAME, "r") as f1:
        file_gid = f3["particles/gid"][...]
        offsets = f3["slab_offsets"][...]
        # format 2: rows in global-id order whatever the rank count, one block per rank
        assert np.array_equal(file_gid, np.arange(file_gid.size))
        assert np.array_equal(offsets, block_starts(file_gid.size, 3))
        # the 3-rank file holds the same bytes as the 1-rank one, dataset by dataset
        for name in f1["particles"]:
            assert np.array_equal(f1["particles"][name][...], f3["particles"][name][...]), name
        for step in f1["steps"]:
            for name in f1["steps"][step]:
                a, b = f1["steps"][step][name][...], f3["steps"][step][name][...]
                assert a.dtype == b.dtype and np.array_equal(a, b), (step, name)
    for out in (serial, parallel):
        assert np.array_equal(out.times, io_write.TIMES)
        assert np.array_equal(out.points, case["points"])
        assert np.array_equal(out.volumes, case["volumes"])
        assert np.array_equal(out.region, case["region"])
        assert np.array_equal(out.static("soil"), case["soil"])
        for time, fields in zip(io_write.TIMES, case["fields"]):
            for name, value in fields.items():
                assert np.array_equal(out.field(name, time), value), (name, time)
    assert parallel.summary["n_ranks"] == 3 and serial.summary["n_ranks"] == 1
    assert parallel.summary["petsc_options"] == {"ts_type": "beuler", "ksp_rtol": "1e-9"}
    # the write path is chosen per rank count (collective MPI-IO only where h5py has MPI)
    assert serial.summary["hdf5_writes"] == "serial"
    assert parallel.summary["hdf5_writes"] in ("serial", "mpio")
    drop = ("n_ranks", "output_wall_time", "hdf5_writes")
    assert {k: v for k, v in parallel.summary.items() if k not in drop} == {
        k: v for k, v in serial.summary.items() if k not in drop
    }
    assert parallel.summary["rejected_steps"] == io_write.SUMMARY["rejected_steps"]


@pytest.mark.mpi
def test_probes_on_one_and_three_ranks(tmp_path: Path, one_rank_output: Path) -> None:
    mpiexec(3, tmp_path, "--empty-rank")
    case = io_write.make_case()
    expected = brute_force_probe_gids(case["points"], io_write.PROBE_POINTS)
    tie = io_write.PROBE_NAMES.index("tie")
    tied = np.flatnonzero(
        np.all(np.abs(case["points"] - [3.0, 5.0]) < 1e-12, axis=1)
        | np.all(np.abs(case["points"] - [3.25, 5.0]) < 1e-12, axis=1)
    )
    assert tied.size == 2 and expected[tie] == tied.min()
    for outdir in (one_rank_output, tmp_path):
        table = io.read_probes(outdir / "probes_H.csv")
        for column, name in enumerate(io_write.PROBE_NAMES):
            truth = [fields["H"][expected[column]] for fields in case["fields"]]
            assert np.array_equal(table[name], truth), (outdir, name)
        q = np.load(outdir / "q_at_probes.npy")
        assert np.array_equal(q, case["fields"][-1]["q"][expected])


@pytest.mark.mpi
@pytest.mark.parametrize("driver", ["serial", "mpio"])
def test_restart_states_that_differ_by_rank_are_written_as_rank_0s(tmp_path: Path,
                                                                   driver: str) -> None:
    """Each rank's restart state holds its own wall time. With MPI-IO, HDF5 metadata must be
    the same on every rank: before the fix the file held rank 2's state here, and on the zoned
    dam at dx 0.05 on 2 ranks H5Fclose hung at output 18 (the ranks in different barriers).
    Rank 0's state is written, whatever the driver."""
    try:
        mpiexec(3, tmp_path, "--rank-state", "--hdf5", driver)
    except AssertionError as e:
        if driver == "mpio" and "needs h5py built with MPI" in str(e):
            pytest.skip("h5py without MPI here")
        raise
    with h5py.File(tmp_path / io.HDF5_NAME, "r") as f:
        for step in f["steps"]:
            state = json.loads(f["steps"][step][RESTART_GROUP].attrs["state"])
            assert state["rank"] == 0 and state["wall_time"] == pytest.approx(1.0 / 3.0)
        assert json.loads(f[INTERRUPT_GROUP].attrs["state"])["rank"] == 0
        assert f[INTERRUPT_GROUP].attrs["complete"]


@pytest.mark.mpi
def test_mpio_and_serial_writes_give_the_same_file(tmp_path: Path) -> None:
    """With h5py built with MPI (Debian python3-h5py-mpi, installed by make setup) the ranks
    write collectively through MPI-IO; the token scheme must give the same datasets."""
    import shutil as _shutil

    from faults import cli

    case = Path(__file__).resolve().parents[1] / "cases" / "muskat_dam.py"
    outs = {}
    for driver in ("serial", "mpio"):
        outs[driver] = tmp_path / driver
        p = cli([case, "--dx", "0.18", "--t-end", "0.02", "--out-every", "0.01",
                 "-seepage_balance_tol", "1", "-seepage_hdf5", driver, "-o", outs[driver]], n=2)
        if driver == "mpio" and p.returncode == 2 and "needs h5py built with MPI" in p.stderr:
            pytest.skip("h5py without MPI here")
        assert p.returncode == 0, p.stderr[-2000:]
        assert io.load(outs[driver]).summary["hdf5_writes"] == driver
    assert _shutil.which("mpiexec")
    with h5py.File(outs["serial"] / io.HDF5_NAME, "r") as a, \
            h5py.File(outs["mpio"] / io.HDF5_NAME, "r") as b:
        names = []
        a.visit(lambda n: names.append(n) if isinstance(a[n], h5py.Dataset) else None)
        assert len(names) > 10
        for name in names:
            assert np.array_equal(a[name][...], b[name][...]), name
