"""The results store on a full database and beside another writer (found by the fault matrix,
issue 19): the error says what is wrong, nothing committed changes, and the store works again
once the cause is gone."""

from __future__ import annotations

import sqlite3

import pytest

from cell.results.store import ResultStore
from cell.status import Verdict


@pytest.fixture
def store(tmp_path):
    s = ResultStore(tmp_path / "store")
    s.open()
    yield s
    s.close()


def test_a_full_database_names_itself_and_the_store_recovers(store: ResultStore) -> None:
    done = store.begin_part(1, 7)
    store.finish_part(done, Verdict.OK, "clean", 1.0)
    db = store.db
    limit = int(db.execute("PRAGMA max_page_count").fetchone()[0])
    db.execute(f"PRAGMA max_page_count = {int(db.execute('PRAGMA page_count').fetchone()[0])}")
    with pytest.raises(sqlite3.OperationalError, match="full"):  # not 'no transaction is active'
        for serial in range(2, 400):  # until a page more is needed
            store.finish_part(store.begin_part(serial, 7), Verdict.NOK, "x" * 2000, 1.0)
    assert not db.in_transaction
    db.execute(f"PRAGMA max_page_count = {limit}")
    again = store.begin_part(500, 7)  # the store works again: no transaction was left open
    store.finish_part(again, Verdict.NOK, "defect", 1.0)
    rows = {p.serial: p for p in store.parts()}
    assert rows[1].verdict == "OK" and rows[1].reason == "clean"
    assert rows[500].verdict == "NOK"


def test_a_failed_commit_leaves_no_transaction_open(store: ResultStore, tmp_path) -> None:
    other = sqlite3.connect(tmp_path / "store" / "results.sqlite", isolation_level=None)
    store.db.execute("PRAGMA busy_timeout = 50")  # do not wait 10 s for the other writer
    other.execute("BEGIN IMMEDIATE")
    try:
        with pytest.raises(sqlite3.OperationalError, match="locked"):
            store.begin_part(1, 7)
        assert not store.db.in_transaction
    finally:
        other.execute("ROLLBACK")
        other.close()
    pid = store.begin_part(2, 7)
    store.finish_part(pid, Verdict.OK, "clean", 1.0)
    assert [p.serial for p in store.parts()] == [2]
