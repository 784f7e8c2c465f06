"""The units of work `rdb <command> --plan` prints (schemas/rdb.Plan.json)."""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass, field
from pathlib import Path


class PlanError(RuntimeError):
    """`rdb ... --plan` failed: its one error line says why."""


@dataclass(frozen=True)
class Unit:
    """One unit of work, as Rust planned it; Python computes no key."""

    kind: str
    name: str
    key: str
    upstream: tuple[str, ...]
    outputs: tuple[str, ...]
    args: tuple[str, ...]
    done: bool
    fold: str | None = None
    stage: str | None = None
    inputs: tuple[str, ...] = field(default=(), compare=False)

    @classmethod
    def from_json(cls, u: dict) -> "Unit":
        return cls(
            kind=u["kind"],
            name=u["name"],
            key=u["key"],
            upstream=tuple(u["upstream"]),
            outputs=tuple(u["outputs"]),
            args=tuple(u["args"]),
            done=u["done"],
            fold=u.get("fold"),
            stage=u.get("stage"),
            inputs=tuple(u["inputs"]),
        )


def plan(rdb: str, project: Path, args: list[str]) -> list[Unit]:
    """Runs `rdb ARGS --plan` in the project folder and reads its units."""
    cmd = [rdb, *args, "--plan"]
    done = subprocess.run(cmd, cwd=project, capture_output=True, text=True)
    if done.returncode != 0:
        line = done.stderr.strip().splitlines()[-1:] or [f"exit code {done.returncode}"]
        raise PlanError(f"{' '.join(cmd)}: {line[0]}")
    return [Unit.from_json(u) for u in json.loads(done.stdout)["units"]]


def unique(units: list[Unit]) -> list[Unit]:
    """The units once per key, in first-seen order: a sweep's configs share
    each fold's R, R adapted and D, which are then scheduled once."""
    seen: dict[str, Unit] = {}
    for u in units:
        seen.setdefault(u.key, u)
    return list(seen.values())
