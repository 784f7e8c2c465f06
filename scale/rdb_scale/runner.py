"""Hands planned units to Ray: one task per key, upstream keys as task
dependencies, every attempt recorded in `runs/<id>/tasks.jsonl`."""

from __future__ import annotations

import ctypes
import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import ray

from .plan import Unit, unique

# A worker that dies mid-task (its node lost, its process killed) is retried
# by Ray on another node; a unit that fails on its input is not.
MAX_RETRIES = 3


class UnitFailed(Exception):
    """`rdb` exited non-zero on a unit: bad input or a bug, never retried."""

    def __init__(self, name: str, code: int, line: str):
        super().__init__(name, code, line)
        self.name, self.code, self.line = name, code, line

    def __str__(self) -> str:
        return f"{self.name}: {self.line} (exit code {self.code})"


class UnitKilled(Exception):
    """`rdb` was killed by a signal (out of memory, say): retried."""


@dataclass(frozen=True)
class Context:
    """Where units run and what they run with, the same on every node."""

    rdb: str
    project: Path
    run_dir: Path
    cpus_per_task: int = 1


def _die_with_parent() -> None:
    """In the child: die when the Ray worker that started it dies, as a
    process on a lost machine does, so that a retry never races it."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL)


def _bytes(project: Path, outputs: tuple[str, ...]) -> int:
    total = 0
    for o in outputs:
        p = project / o
        if p.is_file():
            total += p.stat().st_size
        elif p.is_dir():
            total += sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
    return total


def _write_json(path: Path, value: dict) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps(value))
    tmp.replace(path)


@ray.remote(max_retries=MAX_RETRIES, retry_exceptions=[UnitKilled])
def run_unit(unit: Unit, ctx: Context, *_upstream: dict) -> dict:
    """Runs one unit's `rdb` command on this node (upstream results are
    only waited for)."""
    record = {
        "key": unit.key,
        "kind": unit.kind,
        "name": unit.name,
        "node": ray.get_runtime_context().get_node_id(),
        "host": socket.gethostname(),
        "start": time.time(),
        "outcome": "started",
    }
    attempts = ctx.run_dir / "attempts"
    attempts.mkdir(parents=True, exist_ok=True)
    path = attempts / f"{unit.key[:16]}-{uuid.uuid4().hex[:12]}.json"
    _write_json(path, record)
    env = dict(os.environ, RAYON_NUM_THREADS=str(ctx.cpus_per_task))
    done = subprocess.run(
        [ctx.rdb, *unit.args],
        cwd=ctx.project,
        env=env,
        capture_output=True,
        text=True,
        preexec_fn=_die_with_parent,
    )
    lines = done.stderr.strip().splitlines()
    record.update(
        end=time.time(),
        exit_code=done.returncode,
        outcome="ok" if done.returncode == 0 else "failed",
        bytes_written=_bytes(ctx.project, unit.outputs),
        error=lines[-1] if done.returncode != 0 and lines else None,
    )
    _write_json(path, record)
    if done.returncode < 0:
        raise UnitKilled(f"{unit.name}: killed by signal {-done.returncode}")
    if done.returncode != 0:
        raise UnitFailed(unit.name, done.returncode, record["error"] or "no error line")
    return record


@dataclass
class Outcome:
    """What one phase's run did."""

    planned: int = 0
    already_done: int = 0
    duplicates: int = 0
    ran: list[dict] = field(default_factory=list)
    failures: list[UnitFailed] = field(default_factory=list)


def execute(units: list[Unit], ctx: Context, say=print) -> Outcome:
    """Runs every unit not done, each key once, upstream first; returns
    after every task has finished or failed."""
    once = unique(units)
    out = Outcome(
        planned=len(units),
        duplicates=len(units) - len(once),
        already_done=sum(u.done for u in once),
    )
    refs: dict[str, ray.ObjectRef] = {}
    names: dict[ray.ObjectRef, str] = {}
    for u in once:
        if u.done:
            continue
        deps = [refs[k] for k in u.upstream if k in refs]
        ref = run_unit.options(num_cpus=ctx.cpus_per_task, name=f"{u.kind}:{u.name}").remote(
            u, ctx, *deps
        )
        refs[u.key] = ref
        names[ref] = f"{u.kind} {u.name}"
    pending = list(refs.values())
    while pending:
        ready, pending = ray.wait(pending, num_returns=1)
        for ref in ready:
            try:
                r = ray.get(ref)
                out.ran.append(r)
                say(f"  done  {names[ref]:40s} {r['end'] - r['start']:6.1f} s  on {r['node'][:8]}")
            except ray.exceptions.RayTaskError as e:
                cause = e.cause if isinstance(e.cause, UnitFailed) else None
                if cause and all(f.name != cause.name for f in out.failures):
                    out.failures.append(cause)
                    say(f"  FAIL  {cause}")
                elif cause is None:
                    out.failures.append(UnitFailed(names[ref], -1, str(e).splitlines()[0]))
    return out


def merge_attempts(run_dir: Path) -> list[dict]:
    """Appends this run's attempts to `tasks.jsonl`, in start order, each
    numbered per key; an attempt that never ended was lost with its node."""
    attempts = run_dir / "attempts"
    records = [json.loads(p.read_text()) for p in sorted(attempts.glob("*.json"))]
    records.sort(key=lambda r: r["start"])
    seen: Counter[str] = Counter()
    lines = []
    for r in records:
        seen[r["key"]] += 1
        if r["outcome"] == "started":
            r = dict(r, outcome="lost", end=None)
        lines.append(dict(r, attempt=seen[r["key"]]))
    with open(run_dir / "tasks.jsonl", "a") as f:
        for line in lines:
            f.write(json.dumps(line) + "\n")
    for p in attempts.glob("*.json"):
        p.unlink()
    attempts.rmdir()
    return lines
