"""Benchmark of the compare step: ``python -m cell.vision.bench [--size 1455] [--runs 20]``.

Prints a table of median and 90th-percentile times per stage on a synthetic structured-light
image (registration, threshold test, blobs), for a good part and a part with two defects.
A benchmark, not a test: nothing asserts these times.
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from cell.vision import compare as cmp
from cell.vision.register import register
from cell.vision.variation import teach


def _scene(size: int) -> tuple[np.ndarray, list[np.ndarray]]:
    rng = np.random.default_rng(0)
    small = rng.uniform(0, 255, (size // 6, size // 6, 3)).astype(np.float32)
    base = cv2.resize(small, (size + 12, size + 12), interpolation=cv2.INTER_CUBIC)

    def shot(dx: float, dy: float, seed: int) -> np.ndarray:
        m = np.array([[1, 0, dx], [0, 1, dy]], dtype=np.float32)
        o = cv2.warpAffine(base, m, (size + 12, size + 12))[6:-6, 6:-6]
        noisy = o + np.random.default_rng(seed).normal(0, 1.5, o.shape)
        return np.clip(noisy, 0, 255).astype(np.uint8)

    return base, [shot(0.3 * s, -0.2 * s, s) for s in range(6)] + [shot(1.3, -0.8, 99)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=int, default=1455)
    ap.add_argument("--runs", type=int, default=20)
    args = ap.parse_args()
    _, shots = _scene(args.size)
    model = teach(shots[:6])
    good = shots[6]
    bad = good.copy()
    bad[700:709, 700:709] = 255
    bad[300:306, 1000:1006] = 0
    rows = []
    for name, img in (("good part", good), ("two defects", bad)):
        cmp.compare(model, img)  # warm-up
        t_all, t_reg, c_all = [], [], []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            register(model.template, img)
            t1 = time.perf_counter()
            c1 = time.process_time()
            result = cmp.compare(model, img)
            t2 = time.perf_counter()
            c_all.append(time.process_time() - c1)
            t_reg.append(t1 - t0)
            t_all.append(t2 - t1)
        rows.append(
            (
                name,
                np.median(t_reg),
                np.median(t_all),
                np.percentile(t_all, 90),
                np.median(c_all),
                len(result.blobs),
            )
        )
    # CPU time beside wall time: on a shared machine the wall figure carries the others' load
    # (OpenCV's own threads count in the CPU figure too).
    print(f"compare of a {args.size} x {args.size} x 3 image, {args.runs} runs")
    print(
        f"{'case':<12} {'register ms':>12} {'compare ms':>11} {'p90 ms':>8} {'cpu ms':>7} {'blobs':>6}"
    )
    for name, reg, total, p90, cpu, blobs in rows:
        print(
            f"{name:<12} {1e3 * reg:>12.1f} {1e3 * total:>11.1f} {1e3 * p90:>8.1f}"
            f" {1e3 * cpu:>7.1f} {blobs:>6}"
        )


if __name__ == "__main__":
    main()
