"""Where the interop tests find the pipeline's outputs and binary."""
import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def logs_dir():
    d = pathlib.Path(os.environ.get("RDB_LOGS", ROOT / "recordings" / "mcap"))
    logs = sorted(d.glob("*.mcap"))
    assert logs, f"no scene logs in {d}: run `just ingest` first"
    return d


@pytest.fixture(scope="session")
def tables_dir():
    d = pathlib.Path(os.environ.get("RDB_TABLES", ROOT / "recordings" / "tables"))
    assert sorted(d.glob("*.arrow")), f"no tables in {d}: run `just ingest` first"
    return d


@pytest.fixture(scope="session")
def rdb_bin():
    b = pathlib.Path(os.environ.get("RDB_BIN", ROOT / "target" / "debug" / "rdb"))
    assert b.exists(), f"{b} not built"
    return b
