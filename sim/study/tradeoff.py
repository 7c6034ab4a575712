"""What ``cell bench tradeoff`` computes from its renders: error, speed-up at 1 %, the plot.

rel_rmse: the RMSE over the pixels that lie wholly on the part (every 4 x 4 sub-sample ray hits
the plate, so the background and the partly covered edge pixels, which only say how the part's
silhouette is anti-aliased, are left out), divided by the reference's mean there, after an
exposure match: the image is scaled by the least-squares gain that best fits the reference, so
a global scale difference (an emitter normalisation) is not counted as error but every spatial
difference is.

Speed-up at a target error (default 1 %): the fast engine's time is that of its cheapest
measured configuration reaching the target; Mitsuba's is interpolated between its two sample
counts that bracket the target, log-time against log-error (its error falls as 1/sqrt(spp) and
its time grows as spp, so the log-log line is the right model), or extrapolated along that law
from its best point when no measured count reaches the target. Interpolating gives Mitsuba the
benefit of a sample count we did not measure, so the speed-up is conservative.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sim.camera import plate
from sim.camera.scene import Scene


def part_mask(scene: Scene) -> np.ndarray:
    """(H, W) True where the whole pixel shows the plate: its four corners' rays land on it
    (the plate's image is convex, so then all of the pixel does). Corners, not sub-sample
    centres: a pixel with a sliver of background thinner than the sub-samples' spacing would
    otherwise count as on the part, and its coverage error as the engine's."""
    cam = plate.camera(scene)
    w, h = cam.width_px, cam.height_px
    u = np.arange(w + 1) - w / 2
    v = h / 2 - np.arange(h + 1)
    d = cam.forward + (u[None, :, None] * cam.right + v[:, None, None] * cam.up) / cam.focal_px
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    p, hit = plate.intersect_plane(cam.origin_mm, d)
    on = hit & plate.on_plate(scene, p[..., 0], p[..., 1])  # (H + 1, W + 1) corners
    return np.asarray(on[:-1, :-1] & on[1:, :-1] & on[:-1, 1:] & on[1:, 1:])


def rel_rmse(image: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> float:
    """RMSE over ``mask`` / reference mean over ``mask``, after the least-squares gain."""
    if image.shape != reference.shape:
        raise ValueError(f"image {image.shape} and reference {reference.shape} differ in shape")
    a = image[mask].astype(np.float64).ravel()
    r = reference[mask].astype(np.float64).ravel()
    if r.size == 0 or r.mean() <= 0:
        return math.nan
    aa = float(a @ a)
    gain = float(a @ r) / aa if aa > 0 else 1.0
    return float(np.sqrt(np.mean((gain * a - r) ** 2)) / r.mean())


def _loglog(t0: float, e0: float, t1: float, e1: float, target: float) -> float:
    if e0 == e1:
        return min(t0, t1)
    f = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
    return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0)))


def time_at(points: Sequence[tuple[float, float]], target: float, interpolate: bool) -> float:
    """Seconds to reach ``target`` error from (time_s, rel_rmse) points; inf if unreachable
    (fast engine) — see the module docstring for the Mitsuba model."""
    pts = sorted((t, e) for t, e in points if math.isfinite(e) and t > 0)
    ok = [t for t, e in pts if e <= target]
    if not interpolate:
        return min(ok) if ok else math.inf
    if not pts:
        return math.inf
    for (t0, e0), (t1, e1) in itertools.pairwise(pts):
        if e0 > target >= e1:
            return _loglog(t0, e0, t1, e1, target)
    if pts[0][1] <= target:
        return pts[0][0]  # even the cheapest count is below the target: no credit beyond it
    t_best, e_best = min(pts, key=lambda p: p[1])
    return t_best * (e_best / target) ** 2


def speedups(
    rows: Iterable[Mapping[str, Any]],
    fast: str,
    slow: str = "mitsuba",
    target: float = 0.01,
    time_key: str = "time_s",
) -> list[dict[str, Any]]:
    """Per scene: time (``time_key``: wall ``time_s`` or ``cpu_s``) of ``fast`` and ``slow`` to
    reach ``target`` and their ratio."""
    pts: dict[tuple[str, str], list[tuple[float, float]]] = defaultdict(list)
    # which configuration of the fast engine gave each (time, error) point
    names: dict[tuple[str, float, float], str] = {}
    for r in rows:
        point = (float(r[time_key]), float(r["rel_rmse"]))
        pts[(r["scene"], r["engine"])].append(point)
        if r["engine"] == fast:
            names.setdefault((r["scene"], *point), str(r.get("preset", "")))
    out = []
    for scene in sorted({s for s, _ in pts}):
        if (scene, fast) not in pts or (scene, slow) not in pts:
            continue
        tf = time_at(pts[(scene, fast)], target, interpolate=False)
        ts = time_at(pts[(scene, slow)], target, interpolate=True)
        chosen = [names[(scene, t, e)] for t, e in pts[(scene, fast)] if t == tf and e <= target]
        out.append(
            {
                "scene": scene,
                "emitter": "screen" if "screen" in scene else "projector",
                f"{fast}_config": chosen[0] if chosen else "",
                f"{fast}_s": tf,
                f"{slow}_s": ts,
                "speedup": ts / tf if math.isfinite(tf) and tf > 0 else 0.0,
            }
        )
    return out


def plot(rows: Sequence[Mapping[str, Any]], path: Path, target: float = 0.01) -> Path:
    """Time against error, one panel per emitter, one line per engine and scene."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"gl": "tab:red", "numpy": "tab:green", "mitsuba": "tab:blue"}
    emitters = [e for e in ("projector", "screen") if any(e in str(r["scene"]) for r in rows)]
    fig, axes = plt.subplots(1, len(emitters), figsize=(6.2 * len(emitters), 4.6), squeeze=False)
    for ax, em in zip(axes[0], emitters, strict=True):
        lines: dict[tuple[str, str], list[tuple[float, float, str]]] = defaultdict(list)
        for r in rows:
            if em in str(r["scene"]) and math.isfinite(float(r["rel_rmse"])):
                lines[(str(r["engine"]), str(r["scene"]))].append(
                    (float(r["time_s"]), 100 * float(r["rel_rmse"]), str(r["preset"]))
                )
        labelled: set[str] = set()
        for (engine, _), pts in sorted(lines.items()):
            pts.sort()
            ax.plot(
                [p[0] for p in pts],
                [p[1] for p in pts],
                "-o",
                ms=3,
                lw=0.9,
                alpha=0.75,
                color=colours.get(engine, "grey"),
                label=None if engine in labelled else engine,
            )
            labelled.add(engine)
        ax.axhline(100 * target, color="k", ls=":", lw=1)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("time per image [s]")
        ax.set_ylabel("relative RMSE over the part [%]")
        ax.set_title(f"{em} scenes")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
