"""Experiment 38's manifests: the robot task on N drawn layouts.

usage:
    python3 38-manifest.py N > 38-drawnN.toml

The recordings are `rdb simulate robot --layouts drawn --drawn N` written to
recordings/robot-drawnN (N = 64 at the default 4000 training frames, N = 128
with `--training-frames 8000`: 62 frames a layout in both); the scenes are named
robot_drawnN_01.., the validation configuration robot_drawnN_val (experiment
44, the simulator's untied_val) and the test robot_drawnN_acw, so that each
N's tables, checkpoints and scores stay apart. Paths are relative to
docs/experiments.
"""
import sys

n = int(sys.argv[1])
print(f"""# Experiment 38's manifest for {n} drawn layouts, written by 38-manifest.py:
# `rdb simulate robot --layouts drawn --drawn {n}` in recordings/robot-drawn{n},
# validated on the untied family's untied_val and tested on its untied_acw,
# each under a name of its own.""")
print("recording = [")
topics = 'camera_topic = "/overhead_camera/image", position_topic = "/gripper/position", protocol = "robot"'
for i in range(1, n + 1):
    print(f'  {{ name = "robot_drawn{n}_{i:02d}", path = "../../recordings/robot-drawn{n}/drawn{i:02d}.mcap", {topics} }},')
print(f'  {{ name = "robot_drawn{n}_val", path = "../../recordings/robot-drawn{n}/untied_val.mcap", {topics} }},')
print(f'  {{ name = "robot_drawn{n}_acw", path = "../../recordings/robot-drawn{n}/untied_acw.mcap", {topics} }},')
print("]")
