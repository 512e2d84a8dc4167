"""What ``quadcosim run`` leaves of a run (issue 26): Parquet by default, bit
for bit the CSV of ``--format csv``, the signals and rows of ``[output]``,
its description; ``quadcosim export`` back to that CSV; ``linearize --run``
on either file."""
import hashlib
import json

import numpy as np
import pytest

from cosim.commands import cli
from cosim.results import read_run, run_description

RUN = ["run", "--preset", "fuzzy", "--scenario", "realistic", "--no-plots"]


def _bits(a: np.ndarray) -> list[int]:
    return np.ascontiguousarray(a).view(np.uint64).tolist()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same 0.5 s realistic run as Parquet (the default) and as CSV."""
    tmp = tmp_path_factory.mktemp("runs")
    (tmp / "c.toml").write_text("[simulation]\nstop_time = 0.5\n")
    out = {}
    for fmt in ("parquet", "csv"):
        out[fmt] = tmp / fmt
        argv = RUN + ["--config", str(tmp / "c.toml"), "--out", str(out[fmt])]
        assert cli.main(argv + ([] if fmt == "parquet" else ["--format", "csv"])) == 0
    return tmp, out


def test_the_parquet_file_equals_the_csv_bit_for_bit_in_every_column(runs):
    _, out = runs
    pq, csv = read_run(out["parquet"] / "fuzzy-realistic.parquet"), read_run(
        out["csv"] / "fuzzy-realistic.csv")
    assert list(pq) == list(csv) and len(pq) == 83 and list(pq)[0] == "time"
    for name in pq:
        assert _bits(pq[name]) == _bits(csv[name]), name
    assert len(pq["time"]) == 501
    summaries = [json.loads((out[f] / "summary.json").read_text()) for f in ("parquet", "csv")]
    files = [s["results"]["realistic"]["fuzzy"]["file"] for s in summaries]
    assert files == ["fuzzy-realistic.parquet", "fuzzy-realistic.csv"]


def test_the_description_names_preset_scenario_and_the_configuration(runs):
    _, out = runs
    about = run_description(out["parquet"] / "fuzzy-realistic.parquet")
    summary = json.loads((out["parquet"] / "summary.json").read_text())
    # the digest: SHA-256 of the configuration's JSON with its keys sorted
    digest = hashlib.sha256(json.dumps(summary["config"], sort_keys=True).encode()).hexdigest()
    assert about["config_sha256"] == summary["config_sha256"] == digest
    assert (about["preset"], about["scenario"], about["status"]) == ("fuzzy", "realistic",
                                                                     "complete")
    assert (about["step"], about["record_every"]) == (1e-3, 1)
    assert about["units"]["wind_x"] == "m/s"


def test_output_signals_keeps_those_columns_and_every_figure(runs):
    tmp, out = runs
    (tmp / "some.toml").write_text("[simulation]\nstop_time = 0.5\n"
                                   "[output]\nsignals = ['z', 'x', 'kp_x', 'm_payload']\n")
    for fmt in ("parquet", "csv"):
        o = tmp / f"some-{fmt}"
        assert cli.main(RUN + ["--config", str(tmp / "some.toml"), "--out", str(o),
                               "--format", fmt]) == 0
        kept = read_run(o / f"fuzzy-realistic.{fmt}")
        # time first, then the diagram's order; m_payload is not recorded in this scenario
        assert list(kept) == ["time", "kp_x", "x", "z"]
        full = read_run(out["parquet"] / "fuzzy-realistic.parquet")
        for name in kept:
            assert _bits(kept[name]) == _bits(full[name])
        summary = json.loads((o / "summary.json").read_text())["results"]["realistic"]["fuzzy"]
        reference = json.loads((out["parquet"] / "summary.json").read_text())
        reference = reference["results"]["realistic"]["fuzzy"]
        assert summary["rmse"] == reference["rmse"]  # y and its reference are not kept
        assert summary["max_abs_error"] == reference["max_abs_error"]


def test_output_record_every_keeps_every_kth_row(runs):
    tmp, out = runs
    (tmp / "every.toml").write_text("[simulation]\nstop_time = 0.5\n[output]\nrecord_every = 5\n")
    o = tmp / "every"
    assert cli.main(RUN + ["--config", str(tmp / "every.toml"), "--out", str(o)]) == 0
    kept = read_run(o / "fuzzy-realistic.parquet")
    full = read_run(out["parquet"] / "fuzzy-realistic.parquet")
    assert len(kept["time"]) == 101
    for name in ("time", "x", "kp_x", "U1_cmd"):
        assert _bits(kept[name]) == _bits(full[name][::5]), name
    assert run_description(o / "fuzzy-realistic.parquet")["record_every"] == 5
    entry = json.loads((o / "summary.json").read_text())["results"]["realistic"]["fuzzy"]
    assert entry["rows"] == 101 and entry["run"]["record_every"] == 5
    # the figures over every step: the full run's (accumulated step by step)
    e = full["x_ref"] - full["x"]
    assert entry["rmse"]["x"] == pytest.approx(float(np.sqrt(np.mean(e * e))), rel=1e-12)
    assert entry["max_abs_error"]["x"] == float(np.max(np.abs(e)))


def test_export_writes_the_csv_of_format_csv_byte_for_byte(runs, tmp_path, capsys):
    _, out = runs
    src = tmp_path / "fuzzy-realistic.parquet"
    src.write_bytes((out["parquet"] / "fuzzy-realistic.parquet").read_bytes())
    assert cli.main(["export", str(src)]) == 0
    written = tmp_path / "fuzzy-realistic.csv"
    assert capsys.readouterr().out.strip() == str(written)
    expected = (out["csv"] / "fuzzy-realistic.csv").read_bytes()
    assert written.read_bytes() == expected
    # --out, in a folder made for it; an existing file only with --force
    other = tmp_path / "sub" / "copy.csv"
    assert cli.main(["export", str(src), "--out", str(other)]) == 0
    assert other.read_bytes() == expected
    assert cli.main(["export", str(src), "--out", str(other)]) == 2
    assert "argument '--out': exists; --force replaces it" in capsys.readouterr().err
    other.write_text("time [s],x [m]\n0,1\n")  # a quadcosim CSV: replaced
    assert cli.main(["export", str(src), "--out", str(other), "--force"]) == 0
    assert other.read_bytes() == expected
    assert not list(tmp_path.rglob("*.tmp"))


@pytest.mark.parametrize("case,message", [
    ("missing", "argument 'RUN_FILE': file not found"),
    ("folder", "argument 'RUN_FILE': is a folder, not a file"),
    ("csv", "argument 'RUN_FILE': not a Parquet run (its name must end in .parquet)"),
    ("garbage", "argument 'RUN_FILE': not a readable Parquet file"),
    ("foreign", "argument 'RUN_FILE': not a quadcosim run (no 'quadcosim' in its metadata)"),
    ("no_time", "argument 'RUN_FILE': not a run: its first column is not 'time'"),
    ("out_json", "argument '--out': must name a .csv file"),
    ("out_folder", "argument '--out': is a folder; give a file name"),
    ("not_ours", "argument '--out': is not a CSV written by quadcosim; --force replaces only one"),
    ("binary", "argument '--out': is not a CSV written by quadcosim"),
])
def test_export_refuses_bad_files_in_one_line(runs, tmp_path, capsys, case, message):
    import pyarrow as pa
    import pyarrow.parquet as pq
    _, out = runs
    good = out["parquet"] / "fuzzy-realistic.parquet"
    argv = {"missing": [str(tmp_path / "none.parquet")], "folder": [str(tmp_path)],
            "csv": [str(out["csv"] / "fuzzy-realistic.csv")],
            "out_json": [str(good), "--out", str(tmp_path / "x.json")],
            "out_folder": [str(good), "--out", str(tmp_path / "d.csv")]}.get(case)
    if case == "garbage":
        (tmp_path / "g.parquet").write_text("not parquet")
        argv = [str(tmp_path / "g.parquet")]
    if case in ("foreign", "no_time"):
        schema = pa.schema([pa.field("x", pa.float64())],
                           metadata={"quadcosim": "{}"} if case == "no_time" else None)
        pq.write_table(pa.table({"x": [1.0]}, schema=schema), tmp_path / "f.parquet")
        argv = [str(tmp_path / "f.parquet")]
    if case == "out_folder":
        (tmp_path / "d.csv").mkdir()
    if case in ("not_ours", "binary"):
        target = tmp_path / "notes.csv"
        if case == "not_ours":
            target.write_text("name,phone\nA,1\n")
        else:
            target.write_bytes(b"\xff\xfe\x00binary")
        before = target.read_bytes()
        argv = [str(good), "--out", str(target), "--force"]
    assert cli.main(["export", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("quadcosim export: error: ") and message in err, err
    assert len(err.strip().splitlines()) == 1
    if case in ("not_ours", "binary"):
        assert target.read_bytes() == before


def test_linearize_run_reads_a_parquet_file_as_its_csv(runs, tmp_path, monkeypatch):
    """The Parquet file through the whole command; the CSV hands the analysis
    the same operating point and references (the analysis, a deterministic
    function of them and seconds long, then gives the Parquet file's report)."""
    from cosim.commands import linearize
    _, out = runs
    real, given = linearize.analyse, {}

    def analyse(cfg, *, point, refs, **kw):
        given[point.label.split()[0]] = point, refs
        if "report" not in given:
            given["report"] = real(cfg, point=point, refs=refs, **kw)
        return given["report"]

    monkeypatch.setattr(linearize, "analyse", analyse)
    reports = {}
    for fmt in ("parquet", "csv"):
        o = tmp_path / fmt
        assert cli.main(["linearize", "--run", str(out[fmt] / f"fuzzy-realistic.{fmt}"),
                         "--time", "0.25", "--grid", "2", "--out", str(o), "--no-plots"]) == 0
        report = json.loads((o / "linearization.json").read_text())
        assert report["figures"] == [] and not list(o.glob("*.png"))  # --no-plots
        reports[fmt] = report["operating_point"]
    assert reports["parquet"]["label"] == "fuzzy-realistic.parquet at t = 0.25 s"
    (pq_point, pq_refs), (csv_point, csv_refs) = (given[f"fuzzy-realistic.{f}"]
                                                  for f in ("parquet", "csv"))
    assert csv_point.label == "fuzzy-realistic.csv at t = 0.25 s"
    assert {**csv_point.as_dict(), "label": None} == {**pq_point.as_dict(), "label": None}
    assert csv_refs == pq_refs and len(pq_refs) > 0
