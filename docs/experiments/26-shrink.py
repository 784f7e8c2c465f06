"""Experiment 26's tables, read from runs' review logs: each learned model's
single prediction drawn the share `a` of the way toward constant velocity,
`CV + (1 - a) (B - CV)` (what `eval.shrink` and `eval.ground_shrink` do).

usage:
    python3 26-shrink.py FOLD:RUN_DIR...

For each protocol's log (`review/<fold>.mcap`, `review/<fold>_bench.mcap`;
fold univ's benchmark log is `students001_bench.mcap` and
`students003_bench.mcap`, pooled as metrics.json pools them), the ADE / FDE
at 12 steps of `rdb` and `b_lstm` at each share. Scoring is experiment 23's
(`23-review.py`), so share 0 is metrics.json's `@mean` of a run without a
shrink. The last rows average the folds given, and name the share of least
average ADE for each model.
"""
import importlib.util
import sys
from pathlib import Path

spec = importlib.util.spec_from_file_location("review", Path(__file__).with_name("23-review.py"))
review = importlib.util.module_from_spec(spec)
spec.loader.exec_module(review)

LEARNED = ["rdb", "b_lstm"]
SHARES = [round(0.1 * i, 1) for i in range(11)]
H = review.HORIZON


def logs(run: Path, fold: str, bench: bool) -> list:
    if not bench:
        return [run / "review" / f"{fold}.mcap"]
    own = run / "review" / f"{fold}_bench.mcap"
    if own.exists():
        return [own]
    return sorted((run / "review").glob("students00*_bench.mcap")) if fold == "univ" else [own]


def shrunk(per_model: dict, model: str, share: float) -> dict:
    cv, b = per_model["const_vel"], per_model[model]
    return {
        k: [[c[i] + (1.0 - share) * (g[i] - c[i]) for i in range(2)]
            for c, g in zip(cv[k]["mean"][:H], b[k]["mean"][:H])]
        for k in b
    }


def fold_scores(run: Path, fold: str, bench: bool) -> dict:
    """{model: [(ade, fde) per share]}, pooled over the fold's logs by agent-windows."""
    out = {}
    parts = [review.predictions(p) for p in logs(run, fold, bench)]
    for m in LEARNED:
        rows = []
        for share in SHARES:
            if len(parts) == 1:
                rows.append(review.score(parts[0][m], shrunk(parts[0], m, share)))
                continue
            # Benchmark logs pool their agents: weigh each log by its scored agents.
            tot, n = [0.0, 0.0], 0
            for p in parts:
                k = sum(review.scored(d) for d in p[m].values())
                a, f = review.score(p[m], shrunk(p, m, share))
                tot, n = [tot[0] + a * k, tot[1] + f * k], n + k
            rows.append((tot[0] / n, tot[1] / n))
        out[m] = rows
    return out


def main(runs: list) -> None:
    for bench, name in ((False, "paper"), (True, "benchmark")):
        print(f"\n{name}, {H} steps, ADE / FDE by the share toward constant velocity")
        print("| fold | model | " + " | ".join(f"{s:.1f}" for s in SHARES) + " |")
        print("|---|---|" + "---|" * len(SHARES))
        totals = {m: [[0.0, 0.0] for _ in SHARES] for m in LEARNED}
        for fold, run in runs:
            scores = fold_scores(run, fold, bench)
            for m in LEARNED:
                for t, (a, f) in zip(totals[m], scores[m]):
                    t[0], t[1] = t[0] + a / len(runs), t[1] + f / len(runs)
                cells = " | ".join(f"{a:.3f} / {f:.3f}" for a, f in scores[m])
                print(f"| {fold} | `{m}` | {cells} |")
        for m in LEARNED:
            cells = " | ".join(f"{a:.3f} / {f:.3f}" for a, f in totals[m])
            best = min(range(len(SHARES)), key=lambda i: totals[m][i][0])
            print(f"| average | `{m}` | {cells} |  (least ADE at {SHARES[best]:.1f})")


if __name__ == "__main__":
    main([(a.split(":")[0], Path(a.split(":")[1])) for a in sys.argv[1:]])
