"""`rdb-scale`: the rdb pipeline's stages as Ray tasks.

Each phase asks `rdb <command> --plan` for its units, then runs the ones not
done as Ray tasks. Ingest, frames, train and report are phases in that
order, because each one's keys hash what the one before wrote (a table's
content, a fold's contract).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
import tomllib
from collections import Counter
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import ray

from . import plan as planning
from .runner import Context, Outcome, execute, merge_attempts


@dataclass(frozen=True)
class SweepConfig:
    """One config of a sweep: its name (the report run and the contract's
    name) and the settings it changes."""

    name: str | None
    sets: tuple[str, ...]


def load_sweep(path: Path | None, sets: list[str]) -> list[SweepConfig]:
    """The sweep's configs, each also with the `--set`s every config shares."""
    if path is None:
        return [SweepConfig(None, tuple(sets))]
    try:
        entries = tomllib.loads(path.read_text())["config"]
        configs = [SweepConfig(e["name"], tuple(sets) + tuple(e.get("set", []))) for e in entries]
    except (OSError, KeyError, TypeError, tomllib.TOMLDecodeError) as e:
        raise SystemExit(f"error: sweep {path}: {e!r} (expected [[config]] tables with name and set)")
    if len({c.name for c in configs}) != len(configs):
        raise SystemExit(f"error: sweep {path}: config names repeat")
    return configs


def _config_args(a: argparse.Namespace, c: SweepConfig) -> list[str]:
    args = ["--task", a.task]
    if a.config:
        args += ["--config", a.config]
    for s in c.sets:
        args += ["--set", s]
    return args


def ingest_plans(a: argparse.Namespace):
    yield "ingest", [["ingest", "--manifest", a.manifest]]
    yield "frames", [["frames"]]


def train_plans(a: argparse.Namespace):
    args = []
    for c in load_sweep(a.sweep, a.set):
        contract = ["--contract", c.name] if c.name else []
        args.append(["train", "--fold", a.fold, *_config_args(a, c), *contract])
    yield "train", args


def report_plans(a: argparse.Namespace):
    args = []
    for c in load_sweep(a.sweep, a.set):
        named = ["--contract", c.name, "--run", c.name] if c.name else ["--run", a.run]
        args.append(["report", "--fold", a.fold, *_config_args(a, c), *named])
    yield "report", args


PHASES = {
    "ingest": [ingest_plans],
    "train": [train_plans],
    "report": [report_plans],
    "run": [ingest_plans, train_plans, report_plans],
}


def connect(a: argparse.Namespace):
    """Joins the cluster at `--address`, starts `--local-nodes` nodes, or
    starts Ray on this machine alone; returns the local cluster to stop."""
    ray_opts = dict(log_to_driver=False, include_dashboard=False)
    if a.address:
        ray.init(address=a.address, **ray_opts)
        return None
    if a.local_nodes:
        from ray.cluster_utils import Cluster

        cluster = Cluster(
            initialize_head=True,
            head_node_args={"num_cpus": a.cpus_per_node, "include_dashboard": False},
        )
        for _ in range(a.local_nodes - 1):
            cluster.add_node(num_cpus=a.cpus_per_node)
        ray.init(address=cluster.address, log_to_driver=False)
        return cluster
    ray.init(**ray_opts)
    return None


def run_phases(a: argparse.Namespace, say=print) -> int:
    """Plans and runs each phase of the command; returns the exit code."""
    project = Path(a.project).resolve()
    run_id = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S-") + os.urandom(3).hex()
    run_dir = project / a.runs / run_id
    ctx = Context(rdb=a.rdb, project=project, run_dir=run_dir, cpus_per_task=a.cpus_per_task)
    started = time.time()
    outcomes: list[tuple[str, Outcome]] = []
    cluster = None
    code = 0
    try:
        for phase in PHASES[a.command]:
            for kind, arg_sets in phase(a):
                units = [u for args in arg_sets for u in planning.plan(a.rdb, project, args)]
                if all(u.done for u in units):
                    outcomes.append((kind, execute(units, ctx, say)))
                    continue
                if cluster is None and not ray.is_initialized():
                    cluster = connect(a)
                say(f"{kind}: {sum(not u.done for u in planning.unique(units))} tasks")
                o = execute(units, ctx, say)
                outcomes.append((kind, o))
                if o.failures:
                    code = 2
                    break
            if code:
                break
    except planning.PlanError as e:
        say(f"error: {e}")
        code = 2
    finally:
        attempts = merge_attempts(run_dir) if (run_dir / "attempts").exists() else []
        if ray.is_initialized():
            ray.shutdown()
        if cluster is not None:
            cluster.shutdown()
    summary(outcomes, attempts, run_dir, time.time() - started, say)
    return code


def summary(outcomes, attempts, run_dir: Path, seconds: float, say=print) -> None:
    """The one-screen summary that ends a run."""
    say("")
    say(f"{'phase':8s} {'planned':>8s} {'same key':>9s} {'done before':>12s} {'ran':>5s} {'failed':>7s}")
    for kind, o in outcomes:
        say(
            f"{kind:8s} {o.planned:8d} {o.duplicates:9d} {o.already_done:12d} "
            f"{len(o.ran):5d} {len(o.failures):7d}"
        )
    retried = Counter(r["key"] for r in attempts)
    nodes = Counter(r["node"][:8] for r in attempts if r["outcome"] == "ok")
    lost = sum(r["outcome"] == "lost" for r in attempts)
    per_node = ", ".join(f"{n} {c}" for n, c in sorted(nodes.items()))
    say(
        f"{len(attempts)} attempts ({sum(n > 1 for n in retried.values())} units retried, "
        f"{lost} lost with their node) on {len(nodes)} nodes" + (f": {per_node}" if nodes else "")
    )
    for _, o in outcomes:
        for f in o.failures:
            say(f"failed: {f}")
    if attempts:
        say(f"tasks: {run_dir / 'tasks.jsonl'}")
    say(f"{seconds:.1f} s")


def default_rdb() -> str:
    return os.environ.get("RDB") or shutil.which("rdb") or str(Path("target/debug/rdb").resolve())


def parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    g = common.add_argument_group("cluster and project")
    where = g.add_mutually_exclusive_group()
    where.add_argument("--address", help="join the Ray cluster at ADDR (ray start --head's address)")
    where.add_argument("--local-nodes", type=int, metavar="N", help="start a local cluster of N nodes")
    g.add_argument("--cpus-per-node", type=int, default=1, help="CPUs of each local node (default 1)")
    g.add_argument("--cpus-per-task", type=int, default=1, help="Ray CPUs and RAYON_NUM_THREADS per task")
    g.add_argument("--project", default=".", help="the project folder every node sees (default .)")
    g.add_argument("--rdb", default=default_rdb(), help="the rdb binary, the same path on every node")
    g.add_argument("--runs", default="runs", help="where runs/<id>/tasks.jsonl go, in the project")
    s = common.add_argument_group("what to run")
    s.add_argument("--manifest", default="recordings/manifest.toml")
    s.add_argument("--fold", default="all", help="a fold, or all (default)")
    s.add_argument("--task", default="crowd", help="crowd or robot")
    s.add_argument("--config", help="a TOML file overriding the task's default config")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    s.add_argument("--sweep", type=Path, help="a TOML file of [[config]] name, set = [...]")
    s.add_argument("--run", default="default", help="the report run's name (without --sweep)")
    p = argparse.ArgumentParser(prog="rdb-scale", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("ingest", parents=[common], help="ingest and frames of every manifest entry")
    sub.add_parser("train", parents=[common], help="train every fold (and sweep config)")
    sub.add_parser("report", parents=[common], help="report every trained fold (and sweep config)")
    sub.add_parser("run", parents=[common], help="ingest, train and report")
    b = sub.add_parser("bench", parents=[common], help="time ingest and frames serially and on Ray")
    b.add_argument("--sizes", default="6,18,36", help="recording counts (default 6,18,36)")
    return p


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    if a.command == "bench":
        from .bench import bench

        return bench(a)
    return run_phases(a)


if __name__ == "__main__":
    sys.exit(main())
