"""Recomputes a report's metrics.json from its scores.arrow with polars,
and exits non-zero naming the first entry that differs.

    python tests/interop/metrics_from_scores.py reports/default

The end-to-end report test runs it on the report it makes. The rules are
the protocols' (docs/report.md): under the paper protocol a window's ADE is
the mean over its steps of the mean over the agents scored at that step (a
step with none scores 0), its FDE the mean over the agents scored at the
last step, and every window counts, scored agents or not; under the
benchmark and robot protocols ADE and FDE are means over agents. NLL and
coverage pool every scored position. The `average` scene is the mean over
the folds of each score, for the entries every fold has.
"""
import json
import math
import pathlib
import sys

import polars as pl

KEYS = ["protocol", "fold", "model", "horizon"]


def per_fold(scores: pl.DataFrame) -> dict:
    agents = scores.filter(pl.col("agent").is_not_null())
    windows = scores.select(KEYS + ["scene", "window_start"]).unique()
    counts = (
        windows.group_by(KEYS).agg(pl.len().alias("windows"))
        .join(agents.group_by(KEYS).agg(pl.len().alias("agents")), on=KEYS, how="left")
        .join(
            scores.group_by(KEYS).agg(
                pl.col("nll_sum").sum(),
                pl.col("points").sum(),
                pl.col("inside_1sigma").sum(),
                pl.col("inside_2sigma").sum(),
            ),
            on=KEYS,
        )
    )
    # Benchmark and robot: means over the scored agents.
    by_agent = (
        agents.filter(pl.col("protocol") != "paper")
        .group_by(KEYS)
        .agg(pl.col("ade").mean(), pl.col("fde").mean())
    )
    # Paper: per window, the mean over steps of the per-step mean over agents.
    win = ["scene", "window_start"]
    steps = (
        agents.filter(pl.col("protocol") == "paper")
        .with_columns(pl.int_ranges(pl.col("step_errors").list.len()).alias("step"))
        .explode(["step_errors", "step"])
        .group_by(KEYS + win + ["step"])
        .agg(pl.col("step_errors").mean().fill_null(0.0))
        .group_by(KEYS + win)
        .agg(pl.col("step_errors").sum().alias("step_sum"))
    )
    finals = (
        agents.filter(pl.col("protocol") == "paper")
        .group_by(KEYS + win)
        .agg(pl.col("fde").mean().alias("window_fde"))
    )
    by_window = (
        windows.filter(pl.col("protocol") == "paper")
        .join(steps, on=KEYS + win, how="left")
        .join(finals, on=KEYS + win, how="left")
        .with_columns(
            (pl.col("step_sum").fill_null(0.0) / pl.col("horizon")).alias("ade"),
            pl.col("window_fde").fill_null(0.0).alias("fde"),
        )
        .group_by(KEYS)
        .agg(pl.col("ade").mean(), pl.col("fde").mean())
    )
    table = counts.join(pl.concat([by_agent, by_window]), on=KEYS)
    out: dict = {}
    for r in table.iter_rows(named=True):
        points = r["points"]
        share = (lambda v: v / points) if points else (lambda v: None)
        score = {
            "ade": r["ade"],
            "fde": r["fde"],
            "windows": r["windows"],
            "agents": r["agents"] or 0,
            "nll": share(r["nll_sum"]),
            "coverage_1sigma": share(r["inside_1sigma"]),
            "coverage_2sigma": share(r["inside_2sigma"]),
        }
        out.setdefault(r["protocol"], {}).setdefault(r["fold"], {}).setdefault(
            r["model"], {}
        )[str(r["horizon"])] = score
    return out


def with_average(metrics: dict) -> dict:
    for folds in metrics.values():
        entries = {(m, h) for scores in folds.values() for m, hs in scores.items() for h in hs}
        average: dict = {}
        for m, h in sorted(entries):
            found = [folds[f][m][h] for f in folds if h in folds[f].get(m, {})]
            if len(found) != len(folds):
                continue
            mean = lambda k: sum(s[k] for s in found) / len(found)  # noqa: E731
            maybe = lambda k: None if any(s[k] is None for s in found) else mean(k)  # noqa: E731
            average.setdefault(m, {})[h] = {
                "ade": mean("ade"),
                "fde": mean("fde"),
                "windows": sum(s["windows"] for s in found),
                "agents": sum(s["agents"] for s in found),
                "nll": maybe("nll"),
                "coverage_1sigma": maybe("coverage_1sigma"),
                "coverage_2sigma": maybe("coverage_2sigma"),
            }
        folds["average"] = average
    return metrics


def differences(want: dict, got: dict, path: str = ""):
    if isinstance(want, dict) and isinstance(got, dict):
        for k in sorted(set(want) | set(got)):
            if k not in want or k not in got:
                yield f"{path}/{k}: only in {'metrics.json' if k in want else 'scores.arrow'}"
            else:
                yield from differences(want[k], got[k], f"{path}/{k}")
    elif isinstance(want, float) or isinstance(got, float):
        if want is None or got is None or not math.isclose(want, got, rel_tol=1e-9, abs_tol=1e-12):
            yield f"{path}: metrics.json {want}, scores.arrow {got}"
    elif want != got:
        yield f"{path}: metrics.json {want}, scores.arrow {got}"


def main(run: pathlib.Path) -> int:
    want = json.loads((run / "metrics.json").read_text())
    want.pop("transfer", None)  # Table III's rows are not in scores.arrow.
    got = with_average(per_fold(pl.read_ipc(run / "scores.arrow")))
    diff = list(differences(want, got))
    for d in diff[:20]:
        print(d, file=sys.stderr)
    entries = sum(len(hs) for fs in got.values() for ms in fs.values() for hs in ms.values())
    print(f"{entries} scores recomputed from scores.arrow; {len(diff)} differ from metrics.json")
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main(pathlib.Path(sys.argv[1])))
