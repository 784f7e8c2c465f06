"""rdb-scale on a real local Ray cluster: the distributed pipeline against
the serial one, a node lost mid-task, a sweep, and bad input.

One serial project and one distributed project are built once (module
fixture); the tests check what each step left behind.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

from conftest import RDB, make_project, rdb

SWEEP = {"h16": "b.hidden=16", "h12": "b.hidden=12"}


def scale(project: Path, cluster, *args: str, wait: bool = True):
    """`rdb-scale ARGS` joined to the test cluster, in the project folder."""
    cmd = [sys.executable, "-m", "rdb_scale.cli", *args, "--address", cluster.address]
    cmd += ["--project", str(project), "--rdb", RDB]
    p = subprocess.Popen(cmd, cwd=project, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if not wait:
        return p
    out, _ = p.communicate(timeout=300)
    return p.returncode, out


def digests(root: Path, *folders: str) -> dict[str, str]:
    """SHA-256 of every file under the folders, by path relative to root."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for f in folders
        for p in sorted((root / f).rglob("*"))
        if p.is_file()
    }


def tasks(project: Path) -> list[dict]:
    """Every attempt of every run so far."""
    return [json.loads(l) for f in sorted((project / "runs").glob("*/tasks.jsonl")) for l in f.open()]


def weights(project: Path, contract: str) -> dict[str, str]:
    """Each fold's stages' final weights digests, as its contract names them."""
    out = {}
    for f in sorted((project / "checkpoints").glob(f"*/fold-{contract}.json")):
        for s in json.loads(f.read_text())["stages"]:
            out[f"{f.parent.name}/{s['stage']}"] = s["weights_sha256"]
    return out


def remove_worker_mid_task(project: Path, cluster, driver: subprocess.Popen) -> str:
    """Waits for an R stage to start on the worker node, then removes that
    node (not gracefully: its processes are killed) and adds a fresh one."""
    worker = next(n for n in cluster.worker_nodes)
    deadline = time.time() + 120
    while time.time() < deadline and driver.poll() is None:
        for f in project.glob("runs/*/attempts/*.json"):
            try:
                a = json.loads(f.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            if a["outcome"] == "started" and a["node"] == worker.node_id and a["name"].endswith("/r"):
                cluster.remove_node(worker, allow_graceful=False)
                cluster.add_node(num_cpus=1)
                return a["key"]
        time.sleep(0.02)
    raise AssertionError("no R stage started on the worker node")


@pytest.fixture(scope="module")
def pipelines(tmp_path_factory, cluster):
    """The serial pipeline in one project, the distributed one (with a node
    removed during training) in another, over the same inputs."""
    serial = make_project(tmp_path_factory.mktemp("serial"))
    rdb(serial, "ingest")
    rdb(serial, "frames")
    for name, setting in SWEEP.items():
        common = ["--fold", "all", "--config", "tiny.toml", "--set", setting, "--contract", name]
        rdb(serial, "train", *common)
        rdb(serial, "report", *common, "--run", name)
    dist = make_project(tmp_path_factory.mktemp("distributed"))
    code, ingest_out = scale(dist, cluster, "ingest")
    assert code == 0, ingest_out
    sweep = ["--fold", "all", "--config", "tiny.toml", "--sweep", "sweep.toml"]
    driver = scale(dist, cluster, "train", *sweep, wait=False)
    lost_key = remove_worker_mid_task(dist, cluster, driver)
    train_out, _ = driver.communicate(timeout=300)
    assert driver.returncode == 0, train_out
    code, report_out = scale(dist, cluster, "report", *sweep)
    assert code == 0, report_out
    return {"serial": serial, "dist": dist, "lost_key": lost_key, "out": train_out}


def test_distributed_ingest_and_frames_equal_the_serial_run(pipelines):
    serial, dist = pipelines["serial"], pipelines["dist"]
    folders = ("recordings/mcap", "recordings/tables", "reports/ingest")
    assert digests(dist, *folders) == digests(serial, *folders)
    assert len(digests(dist, "recordings/tables")) == 3 * 3  # frames, agents, stamp


def test_a_second_identical_run_executes_no_task(pipelines, cluster):
    dist = pipelines["dist"]
    before = len(tasks(dist))
    code, out = scale(dist, cluster, "run", "--fold", "all", "--config", "tiny.toml", "--sweep", "sweep.toml")
    assert code == 0, out
    assert len(tasks(dist)) == before, out
    assert "0 attempts" in out, out


def test_a_node_lost_mid_task_is_retried_and_changes_nothing(pipelines):
    serial, dist, key = pipelines["serial"], pipelines["dist"], pipelines["lost_key"]
    attempts = [t for t in tasks(dist) if t["key"] == key]
    assert [t["outcome"] for t in attempts] == ["lost", "ok"], attempts
    assert attempts[1]["node"] != attempts[0]["node"]
    for name in SWEEP:
        assert weights(dist, name) == weights(serial, name)
        assert len(weights(dist, name)) == 3 * 4  # r, r_adapt, d, b per fold
    partial = [p for p in dist.rglob("*") if "partial" in p.name]
    assert partial == [], partial


def test_a_sweep_trains_each_folds_shared_stages_once(pipelines):
    ok = [t for t in tasks(pipelines["dist"]) if t["kind"] == "train" and t["outcome"] == "ok"]
    per_stage = Counter(t["name"] for t in ok)
    for fold in ["eth", "hotel", "zara01"]:
        for stage in ["r", "r_adapt", "d"]:
            assert per_stage[f"{fold}/{stage}"] == 1, per_stage
        assert per_stage[f"{fold}/b"] == 2, per_stage  # one per config
        assert per_stage[f"{fold}/contract"] == 2, per_stage
    assert len({t["key"] for t in ok}) == len(ok), "each key ran once"


def test_the_distributed_report_equals_the_serial_one(pipelines):
    for name in SWEEP:
        metrics = [json.loads((p / "reports" / name / "metrics.json").read_text()) for p in (pipelines["serial"], pipelines["dist"])]
        assert metrics[0] == metrics[1]
        assert set(metrics[0]["paper"]) >= {"eth", "hotel", "zara01"}


def test_a_corrupt_annotation_ends_the_run_naming_file_and_line(tmp_path, cluster):
    project = make_project(tmp_path)
    bad = project / "recordings/scenes/hotel/pixel_pos.csv"
    lines = bad.read_text().splitlines()
    lines[2] = lines[2].replace(lines[2].split(",")[5], "oops", 1)
    bad.write_text("\n".join(lines) + "\n")
    code, out = scale(project, cluster, "ingest")
    assert code == 2, out
    assert "recordings/scenes/hotel/pixel_pos.csv:3: " in out, out
    attempts = tasks(project)
    failed = [t for t in attempts if t["name"] == "hotel"]
    assert [t["outcome"] for t in failed] == ["failed"], "not retried"
    assert failed[0]["exit_code"] == 2
    for scene in ["eth", "zara01"]:
        log = project / f"recordings/mcap/{scene}.mcap"
        assert (log.parent / f"{scene}.mcap.done").exists()
    assert not (project / "recordings/mcap/hotel.mcap").exists()
    assert not (project / "recordings/tables").exists(), "frames never started"
