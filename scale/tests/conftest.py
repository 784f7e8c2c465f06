"""A small project folder: three real scenes cut short, a tiny training
config, and a real local Ray cluster of two 1-CPU nodes."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
RDB = os.environ.get("RDB") or str(REPO / "target/debug/rdb")
SCENES = ["eth", "hotel", "zara01"]

# The e2e tests' tiny config, on three scenes, with a small evaluation.
TINY = (
    'scenes = ["eth", "hotel", "zara01"]\n'
    + (REPO / "tests/tiny.toml").read_text()
    + "[eval]\nsamples = 3\ntemperature_sweep = [1.0]\n"
)

SWEEP = """
[[config]]
name = "h16"
set = ["b.hidden=16"]

[[config]]
name = "h12"
set = ["b.hidden=12"]
"""


def small_scene(dst: Path, scene: str, columns: int) -> None:
    """A scene folder with its annotation cut to its first `columns` observations."""
    src = REPO / "recordings/eth_ucy" / scene
    dst.mkdir(parents=True)
    for f in ["H.txt", "reference.png", "scene.toml"]:
        if (src / f).exists():
            shutil.copy(src / f, dst / f)
    lines = (src / "pixel_pos.csv").read_text().splitlines()
    (dst / "pixel_pos.csv").write_text("".join(",".join(l.split(",")[:columns]) + "\n" for l in lines))


def make_project(root: Path, scenes=SCENES, columns: int = 150) -> Path:
    """A project folder as a user has one: recordings/manifest.toml naming
    scene folders, and the tiny config."""
    rec = root / "recordings"
    entries = []
    for scene in scenes:
        small_scene(rec / "scenes" / scene, scene, columns)
        entries.append(
            f'[[scene]]\nname = "{scene}"\ndir = "scenes/{scene}"\n'
            f'annotation = "pixel_pos.csv"\nprotocol = "paper"\n'
        )
    (rec / "manifest.toml").write_text("\n".join(entries))
    (root / "tiny.toml").write_text(TINY)
    (root / "sweep.toml").write_text(SWEEP)
    return root


def rdb(project: Path, *args: str) -> subprocess.CompletedProcess:
    """The serial pipeline, as a user runs it without Ray."""
    return subprocess.run([RDB, *args], cwd=project, capture_output=True, text=True, check=True)


@pytest.fixture(scope="session")
def cluster():
    """Two real Ray nodes of one CPU each (the head and one worker)."""
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    c.add_node(num_cpus=1)
    c.wait_for_nodes()
    yield c
    c.shutdown()
