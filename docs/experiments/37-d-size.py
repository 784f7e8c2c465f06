"""Experiment 37's table: the drawn robot fold at each D size, ADE / FDE and
what a linear probe reads from h_t, from each run's metrics.json and probe.

usage:
    python3 37-d-size.py LABEL:RUN_DIR...

Each RUN_DIR is `rdb report --task robot-drawn --fold robot_drawn_acw` (or
experiment 38's `robot_drawn64_acw`: the run's one robot fold is read) and
`rdb probe` with the same `--reports`/`--run`. Probe columns are the
image-axes probe (`scene_frame`): test accuracy of `h` and `s,h`, `h`'s
train accuracy, and chance (the training majority class on the test);
with `b.unseen_by_d`, also `h_unseen`, `h` fitted on the scenes D never
saw alone.
"""
import json
import sys
from pathlib import Path


def main() -> None:
    runs = []
    for arg in sys.argv[1:]:
        label, run = arg.split(":", 1)
        folds = json.loads((Path(run) / "metrics.json").read_text())["robot"]
        (fold, m), = ((f, v) for f, v in folds.items() if f != "average")
        p = json.loads((Path(run) / "probe" / f"{fold}.json").read_text())["scene_frame"]
        runs.append((label, m, p, {r["features"]: r for r in p["rows"]}))
    # `h_unseen` (h fitted on the scenes D never saw) exists with b.unseen_by_d alone.
    unseen = any("h_unseen" in rows for _, _, _, rows in runs)
    extra = " probe `h_unseen` train | probe `h_unseen` test |" if unseen else ""
    print("| D | `rdb@mean` | `rdb@best20` | `b_lstm@mean` | `still` | probe `h` train | probe `h` test | probe `s,h` test | probe `s` test |" + extra + " chance |")
    print("|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if unseen else ""))
    pct = lambda x: f"{100 * x:.1f} %"
    for label, m, p, rows in runs:
        cell = lambda k: f"{m[k]['32']['ade']:.3f} / {m[k]['32']['fde']:.3f}"
        held = rows.get("h_unseen")
        cols = (f" {pct(held['train_accuracy'])} | {pct(held['test_accuracy'])} |" if held else " – | – |") if unseen else ""
        print(f"| {label} | " + " | ".join(cell(k) for k in ["rdb@mean", "rdb@best20", "b_lstm@mean", "still"])
              + f" | {pct(rows['h']['train_accuracy'])} | {pct(rows['h']['test_accuracy'])}"
              + f" | {pct(rows['s,h']['test_accuracy'])} | {pct(rows['s']['test_accuracy'])} |" + cols + f" {pct(p['chance'])} |")

if __name__ == "__main__":
    main()
