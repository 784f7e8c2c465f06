# The project's task entry point: every recipe calls the rdb CLI (or cargo).
# All recipes share cargo's dev profile (dependencies at opt-level 3), so the
# dependency tree compiles once for tests, recipes and benchmarks. `./just`
# runs these recipes with a pinned `just` it installs on first use.

set shell := ["bash", "-euo", "pipefail", "-c"]

# `RDB=target-tch/debug/rdb just report` runs another build of the CLI, such
# as the one `just build-tch` makes.
rdb := env_var_or_default("RDB", "cargo run --quiet --bin rdb --")

# The robot task's layout family, `paper`, `untied` or `drawn` (docs/robot.md):
# `just layouts=untied robot` trains and reports the untied layouts' fold.
layouts := "paper"
robot_task := if layouts == "paper" { "robot" } else { "robot-" + layouts }
robot_fold := if layouts == "paper" { "robot_acw" } else { "robot_" + layouts + "_acw" }

# Show the recipes.
default:
    @just --list

# Simulate the robot recordings, ingest every embedded scene and recording, build the frame tables.
ingest: simulate
    {{rdb}} ingest
    {{rdb}} frames

# Write the simulated gripper recordings of every layout family (recordings/robot).
simulate:
    {{rdb}} simulate robot
    {{rdb}} simulate robot --layouts untied
    {{rdb}} simulate robot --layouts drawn

# Ingest one scene folder of your own: just ingest-scene DIR NAME
ingest-scene dir name:
    {{rdb}} ingest --scene-dir {{dir}} --name {{name}}
    {{rdb}} frames recordings/mcap/{{name}}.mcap

# Train one leave-one-out fold: R, R adapted to the test scene, D, then B (cached in checkpoints/).
train fold="zara01" *args="":
    {{rdb}} train --fold {{fold}} {{args}}

# Train every leave-one-out fold.
train-all *args="":
    {{rdb}} train --fold all {{args}}

# Predict, score and write the report for every trained fold (reports/default).
report *args="":
    {{rdb}} report {{args}}

# Train and report every leave-one-out fold (ARGS are settings both take: --set, --config).
report-all *args="":
    {{rdb}} train --fold all {{args}}
    {{rdb}} report --fold all {{args}}

# Build the CLI with cargo's progress shown (the first build takes 15-20 minutes on 2 cores).
build:
    cargo build --bin rdb

# The main job on the default data: build, ingest, train the default fold, report it.
run: build ingest train report

# The robot task: train on the training configurations, report the anticlockwise one (`just layouts=untied robot`: the untied layouts).
robot *args="":
    {{rdb}} train --task {{robot_task}} --fold {{robot_fold}} {{args}}
    {{rdb}} report --task {{robot_task}} --fold {{robot_fold}} {{args}}

# The robot task's validation fold, where settings are chosen (untied and drawn layouts only): `just layouts=drawn robot-validate`, into reports/validation.
robot-validate *args="":
    {{rdb}} train --task {{robot_task}} --fold robot_{{layouts}}_val {{args}}
    {{rdb}} report --task {{robot_task}} --fold robot_{{layouts}}_val --run validation {{args}}

# Probe a trained fold: how well a linear classifier reads where the agent goes from the track, l_t and h_t (reports/default/probe/).
probe fold *args="":
    {{rdb}} probe --fold {{fold}} {{args}}

# The stages as Ray tasks on a cluster or local nodes (`pip install ./scale` first; docs/scale.md): just scale run --local-nodes 2
scale *args="":
    rdb-scale {{args}}

# The transfer experiment (the paper's Table III), crowd to robot and robot to crowd; trains what it needs.
transfer *args="":
    {{rdb}} transfer --robot-task {{robot_task}} {{args}}

# The paper's second experiment from a fresh checkout: ingest, the robot fold, then Table III.
robot-transfer: ingest robot
    {{rdb}} transfer --robot-task {{robot_task}}

# Benchmark ingest and frames steps, with OpenCV's CLAHE beside ours.
bench:
    {{rdb}} bench ingest

# Benchmark one fold's report (prediction throughput and wall time by phase).
bench-report fold="zara01":
    {{rdb}} bench report --fold {{fold}}

# Build the CLI on Burn's LibTorch backend into target-tch/ (PyTorch 2.9.0's python; docs/performance.md).
build-tch python:
    PATH="$(dirname {{python}}):$PATH" LIBTORCH_USE_PYTORCH=1 CARGO_TARGET_DIR=target-tch \
        cargo build --bin rdb --features rdb-models/tch

# Unit, end-to-end and interop tests; tests/setup first installs what only tests need (ffmpeg, .venv).
test:
    tests/setup
    PATH="$PWD/.venv/bin:$PATH" cargo test --workspace
    {{just_executable()}} ingest
    PATH="$PWD/.venv/bin:$PATH" .venv/bin/python -m pytest -q tests/interop
    PATH="$PWD/.venv/bin:$PATH" .venv/bin/python -m pytest -q -p no:cacheprovider scale/tests

# Formatting and lints, as CI would want them.
lint:
    cargo fmt --all -- --check
    cargo clippy --all-targets -- -D warnings
