"""OpenCV's CLAHE on the frames `rdb bench ingest` hands over, timed the same way.

Usage: clahe_opencv.py FRAMES.raw OURS.raw N CLIP TILES REPEATS
Reads N 64x64 RGB frames (uint8, row-major) from FRAMES.raw, applies
cv2.createCLAHE(CLIP, (TILES, TILES)) to each channel on one thread, REPEATS
times, and prints one JSON line: the best pass's seconds, and the mean
absolute difference from OURS.raw.
"""
import json
import sys
import time

import cv2
import numpy as np

frames_path, ours_path = sys.argv[1], sys.argv[2]
n, clip, tiles, repeats = int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5]), int(sys.argv[6])
cv2.setNumThreads(1)
frames = np.fromfile(frames_path, dtype=np.uint8).reshape(n, 64, 64, 3)
ours = np.fromfile(ours_path, dtype=np.uint8).reshape(n, 64, 64, 3)
clahe = cv2.createCLAHE(clipLimit=clip, tileGridSize=(tiles, tiles))
out = np.empty_like(frames)
seconds = float("inf")
for _ in range(repeats):
    start = time.perf_counter()
    for i in range(n):
        for c in range(3):
            out[i, :, :, c] = clahe.apply(np.ascontiguousarray(frames[i, :, :, c]))
    seconds = min(seconds, time.perf_counter() - start)
mad = float(np.abs(out.astype(np.int16) - ours.astype(np.int16)).mean())
print(json.dumps({"seconds": seconds, "mad": mad, "opencv": cv2.__version__}))
