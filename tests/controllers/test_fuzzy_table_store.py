"""The fuzzy tables kept in a folder between processes: read back bit for bit,
never built again, and a damaged or unwritable folder falls back to building."""
from __future__ import annotations

import pytest

from controllers import fuzzy
from controllers.fuzzy import FastEvaluator, default_rule_bases, keep_tables_in


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    keep_tables_in(tmp_path)
    yield tmp_path
    keep_tables_in(None)


def build():
    rbs = default_rule_bases()
    return FastEvaluator([rbs["kp"], rbs["kd"]], n_e=9, n_de=9)


def test_a_kept_table_is_read_back_bit_for_bit_without_building(folder, monkeypatch):
    first = build()
    assert len(list(folder.glob("fuzzy-table-*.npz"))) == 2
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    monkeypatch.setattr(fuzzy, "evaluate_exact", lambda *a: pytest.fail("built again"))
    again = build()
    assert [t[0].tobytes() for t in again.tables] == [t[0].tobytes() for t in first.tables]
    assert [t[1] for t in again.tables] == [t[1] for t in first.tables]
    assert again.centre_error == first.centre_error
    assert again(0.3, -0.2) == first(0.3, -0.2)


def test_a_damaged_or_foreign_file_is_built_again(folder, monkeypatch):
    first = build()
    files = sorted(folder.glob("*.npz"))
    files[0].write_bytes(b"not a table")
    import numpy as np
    with open(files[1], "wb") as fh:  # a table of another size
        np.savez(fh, values=np.zeros(4), anti=np.zeros(4, bool), centre_error=0.0)
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    again = build()
    assert [t[0].tobytes() for t in again.tables] == [t[0].tobytes() for t in first.tables]


def test_a_folder_that_cannot_be_made_keeps_the_tables_in_memory(tmp_path, monkeypatch):
    monkeypatch.setattr(fuzzy, "_TABLE_CACHE", {})
    (tmp_path / "file").write_text("x")
    keep_tables_in(tmp_path / "file" / "sub")
    try:
        t = build()
        assert t(0.0, 0.0) == build()(0.0, 0.0)
        assert not list(tmp_path.glob("file/**/*.npz"))
    finally:
        keep_tables_in(None)
