"""`rdb-scale bench`: ingest and frames of N simulated recordings, serially,
on one local Ray node and on two (one CPU each), and a cached rerun; prints
a table. The recordings are the simulator's, with other seeds."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import ray

from . import plan as planning
from .runner import Context, execute, merge_attempts

CONFIGS = ["cw1", "cw2", "cw3", "cw4", "acw"]


def make_recordings(rdb: str, root: Path, n: int) -> None:
    """N recordings (five per simulator seed) and a manifest naming them."""
    entries = []
    for i in range(n):
        seed, config = 100 + i // len(CONFIGS), CONFIGS[i % len(CONFIGS)]
        out = root / "recordings" / f"robot-{seed}"
        if not out.exists():
            subprocess.run(
                [rdb, "simulate", "robot", "--seed", str(seed), "--out", str(out)],
                check=True,
                capture_output=True,
            )
        entries.append(
            f'[[recording]]\nname = "robot_{seed}_{config}"\npath = "robot-{seed}/{config}.mcap"\n'
            'camera_topic = "/overhead_camera/image"\nposition_topic = "/gripper/position"\n'
            'protocol = "robot"\n'
        )
    (root / "recordings" / "manifest.toml").write_text("\n".join(entries))


def clean_outputs(root: Path) -> None:
    for d in ["recordings/mcap", "recordings/tables", "reports", "runs"]:
        shutil.rmtree(root / d, ignore_errors=True)


PHASES = [["ingest", "--manifest", "recordings/manifest.toml"], ["frames"]]


def serial(rdb: str, root: Path) -> tuple[float, int]:
    """Every unit one after another, one thread: the work without an engine."""
    env = dict(os.environ, RAYON_NUM_THREADS="1")
    started, tasks = time.perf_counter(), 0
    for args in PHASES:
        for u in planning.plan(rdb, root, args):
            subprocess.run([rdb, *u.args], cwd=root, env=env, check=True, capture_output=True)
            tasks += 1
    return time.perf_counter() - started, tasks


def on_ray(rdb: str, root: Path) -> tuple[float, int]:
    """Both phases on the connected cluster: plan, run, merge the attempts."""
    ctx = Context(rdb=rdb, project=root, run_dir=root / "runs" / "bench")
    started, tasks = time.perf_counter(), 0
    for args in PHASES:
        tasks += len(execute(planning.plan(rdb, root, args), ctx, say=lambda _: None).ran)
    if (ctx.run_dir / "attempts").exists():
        merge_attempts(ctx.run_dir)
    return time.perf_counter() - started, tasks


@ray.remote(num_cpus=1)
def _version(rdb: str) -> None:
    subprocess.run([rdb, "--version"], check=True, capture_output=True)


def engine_overhead(rdb: str, tasks: int = 200) -> float:
    """Seconds a task costs the engine beyond its own work: `tasks` runs of
    `rdb --version` as Ray tasks on one 1-CPU node, against the same runs
    one after another in this process."""
    started = time.perf_counter()
    for _ in range(tasks):
        subprocess.run([rdb, "--version"], check=True, capture_output=True)
    direct = time.perf_counter() - started
    started = time.perf_counter()
    ray.get([_version.remote(rdb) for _ in range(tasks)])
    return (time.perf_counter() - started - direct) / tasks


def cluster_of(nodes: int):
    from ray.cluster_utils import Cluster

    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    for _ in range(nodes - 1):
        c.add_node(num_cpus=1)
    c.wait_for_nodes()
    ray.init(address=c.address, log_to_driver=False)
    return c


def bench(a: argparse.Namespace) -> int:
    sizes = [int(s) for s in a.sizes.split(",")]
    rows = []
    with tempfile.TemporaryDirectory(dir=a.project) as tmp:
        root = Path(tmp)
        for n in sizes:
            make_recordings(a.rdb, root, n)
            clean_outputs(root)
            serial_s, tasks = serial(a.rdb, root)
            row = {"n": n, "tasks": tasks, "serial": serial_s}
            for nodes in (1, 2):
                clean_outputs(root)
                c = cluster_of(nodes)
                try:
                    if nodes == 1 and "overhead" not in locals():
                        overhead = engine_overhead(a.rdb)
                    row[nodes], ran = on_ray(a.rdb, root)
                    assert ran == tasks, (ran, tasks)
                    if nodes == 2:
                        row["cached"], again = on_ray(a.rdb, root)
                        assert again == 0, again
                finally:
                    ray.shutdown()
                    c.shutdown()
            rows.append(row)
            print(f"  measured {n} recordings", flush=True)
    print()
    print(
        f"{'recordings':>10s} {'tasks':>6s} {'serial s':>9s} {'1 node s':>9s} {'2 nodes s':>10s} "
        f"{'speed-up':>9s} {'cached rerun s':>15s}"
    )
    for r in rows:
        print(
            f"{r['n']:10d} {r['tasks']:6d} {r['serial']:9.1f} {r[1]:9.1f} {r[2]:10.1f} "
            f"{r['serial'] / r[2]:8.2f}x {r['cached']:15.2f}"
        )
    last = rows[-1]
    per_unit = last["serial"] / last["tasks"]
    plan_per_unit = last["cached"] / last["tasks"]
    units = 20_000
    minutes = (units * (per_unit + overhead) / 400 + units * plan_per_unit) / 60
    print()
    print(f"per unit, serial on one CPU: {per_unit:.3f} s (ingest and frames of one recording: two units)")
    print(f"engine overhead per task (200 `rdb --version` tasks, one node): {overhead * 1000:.1f} ms")
    print(f"planning per unit (the cached rerun): {plan_per_unit * 1000:.1f} ms")
    print(
        f"10,000 recordings ({units} units) on 400 cores: about {minutes:.1f} min "
        f"(work and overhead spread over 400 cores, planning in one driver)"
    )
    return 0
