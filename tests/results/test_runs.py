"""A run's signals as Parquet: bit for bit the CSV it replaces, its units and
description in the metadata, about a quarter of the CSV's size, and a clear
error for a file that cannot be one."""
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cosim import default_config, simulate
from cosim.recorder import SimulationResult
from cosim.results import (read_csv, read_parquet, read_run, run_description, run_file_name,
                           write_parquet, write_run)


@pytest.fixture(scope="module")
def realistic():
    """A 10 s realistic run: noise, wind and disturbances make every column busy."""
    cfg = default_config().replace(simulation__stop_time=10.0)
    return simulate(cfg, preset="fuzzy", scenario="realistic", engine="compiled")


@pytest.fixture(scope="module")
def written(realistic, tmp_path_factory):
    """The run written once as Parquet and as CSV (the CSV takes seconds)."""
    tmp = tmp_path_factory.mktemp("written")
    return (write_run(tmp / "r.parquet", realistic, {"preset": "fuzzy"}),
            write_run(tmp / "r.csv", realistic))


def test_a_parquet_run_equals_its_csv_bit_for_bit_in_every_column(realistic, written):
    pq_path, csv_path = written
    from_pq, from_csv = read_run(pq_path), read_run(csv_path)
    assert list(from_pq) == list(from_csv) == realistic.names
    for i, name in enumerate(realistic.names):
        # bit for bit: the same 64 bits, NaN included
        assert from_pq[name].dtype == np.float64
        assert from_pq[name].view(np.uint64).tolist() == realistic.data[:, i].view(np.uint64).tolist()
        assert from_pq[name].view(np.uint64).tolist() == from_csv[name].view(np.uint64).tolist()
    # BYTE_STREAM_SPLIT + zstd: measured 11.9 MB for the 30 s realistic run's 45 MB of
    # CSV (3.8x), 3.7x for these 10 s
    assert pq_path.stat().st_size < csv_path.stat().st_size / 3.5
    assert not list(pq_path.parent.glob("*.tmp"))


def test_the_metadata_holds_units_status_and_description(realistic, tmp_path):
    path = write_parquet(tmp_path / "r.parquet", realistic, {"preset": "fuzzy", "digest": "ab"})
    about = run_description(path)
    assert about["status"] == "complete" and about["error"] is None
    assert about["preset"] == "fuzzy" and about["digest"] == "ab"
    assert about["units"]["x"] == "m" and about["units"]["phi_dot"] == "rad/s"
    assert about["units"]["time"] == "s"
    # the encoding asked for is the one written (each column, no dictionary)
    meta = pq.ParquetFile(path).metadata.row_group(0).column(1)
    assert "BYTE_STREAM_SPLIT" in meta.encodings and meta.compression == "ZSTD"


def test_a_partial_run_is_named_and_described_as_such(tmp_path):
    partial = SimulationResult(names=["time", "x"], data=np.array([[0.0, 1.0], [0.01, np.nan]]),
                               status="partial", error={"time": 0.01, "message": "FMU failed"})
    name = run_file_name(partial, "fuzzy-ideal")
    assert name == "fuzzy-ideal.partial.parquet"
    path = write_run(tmp_path / name, partial)
    assert run_description(path)["error"] == {"time": 0.01, "message": "FMU failed"}
    back = read_parquet(path)
    assert back["x"][0] == 1.0 and np.isnan(back["x"][1])
    diverged = SimulationResult(names=["time"], data=np.zeros((1, 1)), status="diverged")
    assert run_file_name(diverged, "s", "csv") == "s.diverged.csv"
    empty = SimulationResult(names=["time", "x"], data=np.zeros((0, 2)), status="partial")
    assert read_run(write_run(tmp_path / "e.parquet", empty))["x"].shape == (0,)


def test_bad_formats_and_files_are_named(realistic, tmp_path):
    with pytest.raises(ValueError, match="'hdf5' is not one of parquet, csv"):
        run_file_name(realistic, "s", "hdf5")
    with pytest.raises(ValueError, match=r"r\.txt: the extension is not one of \.parquet, \.csv"):
        write_run(tmp_path / "r.txt", realistic)
    with pytest.raises(ValueError, match="file not found"):
        read_run(tmp_path / "missing.parquet")
    (tmp_path / "d.parquet").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        read_run(tmp_path / "d.parquet")
    (tmp_path / "junk.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(ValueError, match="junk.parquet: not a readable Parquet file"):
        read_run(tmp_path / "junk.parquet")
    pq.write_table(pa.table({"x": [1.0]}), tmp_path / "foreign.parquet")
    with pytest.raises(ValueError, match="not a quadcosim run"):
        read_run(tmp_path / "foreign.parquet")
    schema = pa.schema([pa.field("x", pa.int64())], metadata={"quadcosim": json.dumps({})})
    pq.write_table(pa.table({"x": [1]}, schema=schema), tmp_path / "ints.parquet")
    with pytest.raises(ValueError, match="column 'x' is not float64"):
        read_run(tmp_path / "ints.parquet")


def test_csv_still_reads_as_before(realistic, written):
    assert np.array_equal(read_csv(written[1])["x"], realistic["x"])
