"""Run a study sweep on Dask and collect DIR/success.csv, resumably.

Work is cut into chunks of cases that share material, lighting and scale (a batching engine
renders the images of one size together, see ``GlEngine.render_batch``); a worker
renders each case's golden image once and compares the requested defect kinds against it. Each
worker process builds its engine once, on its first chunk, and reuses it (module global: one
engine per process, one thread per process).

By default a LocalCluster of this machine's cores runs the chunks (processes, one thread each);
``scheduler="tcp://HOST:PORT"`` sends them to an existing cluster whose workers have this
package installed. ``workers=0`` runs in this process without Dask (debugging, tiny subsets).
Only this collecting process writes the CSV, as chunks finish (see :mod:`sim.study.results`).
"""

from __future__ import annotations

import json
import os
import platform
import random
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from itertools import groupby
from pathlib import Path
from typing import Any

import numpy as np

from sim.camera import plate
from sim.camera.engines import get_engine
from sim.camera.scene import Engine, Scene
from sim.camera.sensor import Sensor
from sim.study import metric, results
from sim.study.sweep import Case, Sweep

CSV_NAME = results.CSV_NAME
RUNS_NAME = results.RUNS_NAME


@dataclass(frozen=True)
class Chunk:
    """Cases one worker task renders and compares."""

    index: int
    cases: tuple[Case, ...]
    engine: str
    quality: str
    chis: tuple[int, ...] = (metric.DEFAULT_CHI_DN,)  # thresholds [DN]; the first is the main one

    @property
    def images(self) -> int:
        return sum(c.images for c in self.cases)


@dataclass(frozen=True)
class RunSummary:
    rows_total: int  # rows the sweep asks for
    rows_skipped: int  # already in the CSV
    rows_written: int
    chunks: int
    images: int  # images rendered by this run
    wall_s: float


# ----------------------------------------------------------------------------- worker side

_ENGINES: dict[tuple[str, str], Engine] = {}


def _worker_engine(name: str, quality: str) -> Engine:
    key = (name, quality)
    if key not in _ENGINES:
        _ENGINES[key] = get_engine(name, quality)
    return _ENGINES[key]


def _render_all(engine: Engine, scenes: Sequence[Scene]) -> list[np.ndarray]:
    batch = getattr(engine, "render_batch", None)
    if callable(batch):
        return list(batch(list(scenes)))
    return [engine.render(s) for s in scenes]


_SENSOR = Sensor(bits=8, ideal=True)


def to_dn(radiance: np.ndarray) -> np.ndarray:
    """What the study's camera records: 8-bit, ideal (no noise), saturating at full scale."""
    return _SENSOR.expose(radiance)


def compute_chunk(chunk: Chunk) -> list[dict[str, Any]]:
    """Render and compare one chunk; returns its CSV rows. Runs on a worker."""
    engine = _worker_engine(chunk.engine, chunk.quality)
    scenes: list[Scene] = []
    for case in chunk.cases:
        scenes.append(case.scene())
        scenes.extend(case.scene(d) for d in case.defects)
    images = iter(_render_all(engine, scenes))
    rows: list[dict[str, Any]] = []
    for case in chunk.cases:
        golden_scene = case.scene()
        golden = to_dn(next(images))
        full = np.iinfo(golden.dtype).max
        for d in case.defects:
            defective = to_dn(next(images))
            counts = metric.different_pixels_at(golden, defective, chunk.chis)
            expected = metric.expected_defect_pixels(
                plate.defect_area_mm2(d, golden_scene.defects.size_mm), case.px_per_mm
            )
            s = metric.Success(
                counts[0], expected, counts[0] / expected, metric.rate(counts[0], expected)
            )
            extra = {
                results.chi_column(c): metric.rate(n, expected)
                for c, n in zip(chunk.chis[1:], counts[1:], strict=True)
            }
            rows.append(
                {
                    "material": case.material,
                    "pattern": case.config.pattern,
                    "rog_mm": case.config.rog_mm,
                    "levels": case.config.levels,
                    "px_per_mm": case.px_per_mm,
                    "view_deg": case.view_deg,
                    "light_deg": case.light_deg,
                    "defect": d,
                    "success_rate": s.success_rate,
                    "raw_ratio": s.raw_ratio,
                    "diff_pixels": s.diff_pixels,
                    "expected_pixels": s.expected_pixels,
                    "quality": chunk.quality,
                    "engine": chunk.engine,
                    "width_px": golden.shape[1],
                    "height_px": golden.shape[0],
                    "golden_mean_dn": float(golden.mean()) if golden.size else 0.0,
                    "golden_saturated": float(np.mean(golden.max(axis=-1) >= full))
                    if golden.size
                    else 0.0,
                    **extra,
                }
            )
    return rows


# --------------------------------------------------------------------------- planning


def _case_key(case: Case, defect: str) -> results.RowKey:
    c = case.config
    return results.row_key(
        {
            "material": case.material,
            "pattern": c.pattern,
            "rog_mm": c.rog_mm,
            "levels": c.levels,
            "px_per_mm": case.px_per_mm,
            "view_deg": case.view_deg,
            "light_deg": case.light_deg,
            "defect": defect,
        }
    )


def pending_cases(cases: Iterable[Case], done: set[results.RowKey]) -> Iterator[Case]:
    """The cases still to compute, each with only its defect kinds not yet in the table."""
    for case in cases:
        todo = tuple(d for d in case.defects if _case_key(case, d) not in done)
        if todo:
            yield replace(case, defects=todo)


# A chunk holds about as many pixels as 40 images of 180 x 180 (ten cases at 15 px/mm): large
# enough that a batching engine fills its draws and per-task overhead vanishes, small enough
# that an interruption loses little and the progress bar moves.
CHUNK_PIXELS = 40 * 180 * 180


def plan_chunks(
    cases: Iterable[Case],
    engine: str,
    quality: str,
    max_pixels: int = CHUNK_PIXELS,
    max_cases: int = 100,
    seed: int = 0,
    chis: tuple[int, ...] = (metric.DEFAULT_CHI_DN,),
) -> list[Chunk]:
    """Group cases of one material, lighting and scale into chunks of at most ``max_pixels``
    rendered pixels and ``max_cases`` cases, in a seeded shuffled order so the progress bar's
    rate (and ETA) is representative from the start."""

    def group(c: Case) -> tuple[Any, ...]:
        return (c.material, c.config, c.px_per_mm)

    chunks: list[tuple[Case, ...]] = []
    for _, members in groupby(sorted(cases, key=group), key=group):
        current: list[Case] = []
        pixels = 0
        for case in sorted(members, key=lambda c: (c.view_deg, c.light_deg)):
            w, h = plate.image_size(case.scene())
            cost = w * h * case.images
            if current and (pixels + cost > max_pixels or len(current) >= max_cases):
                chunks.append(tuple(current))
                current, pixels = [], 0
            current.append(case)
            pixels += cost
        if current:
            chunks.append(tuple(current))
    random.Random(seed).shuffle(chunks)
    return [Chunk(i, g, engine, quality, chis) for i, g in enumerate(chunks)]


# ----------------------------------------------------------------------------- the run


def _source_version() -> str:
    """The tree's commit, with ``-dirty`` when files differ from it (what rendered the rows)."""
    import subprocess

    try:
        return subprocess.run(
            ["git", "describe", "--always", "--dirty"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _machine() -> dict[str, Any]:
    return {
        "host": platform.node(),
        "cpu": _cpu_model(),
        "cores": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
    }


def default_workers() -> int:
    return len(os.sched_getaffinity(0))


def _check_table(rows: list[dict[str, Any]], engine: str, quality: str, path: Path) -> None:
    others = {(r["engine"], r["quality"]) for r in rows} - {(engine, quality)}
    if others:
        found = ", ".join(f"{e}/{q}" for e, q in sorted(others))
        raise ValueError(
            f"{path} holds results of {found}; this run is {engine}/{quality}. "
            "Use another --out directory so one table never mixes engines or presets."
        )


def _check_chis(path: Path, chis: tuple[int, ...], runs: list[dict[str, Any]]) -> None:
    """A table is resumed only at the thresholds it was started with: its header names the
    further ones, runs.jsonl the first (runs before --chi-dn existed used 1 DN)."""
    want = results.columns(chis)
    have = results.header(path)
    if have is not None and have != want:
        extra = [c for c in have if c.startswith(results.CHI_PREFIX)]
        raise ValueError(
            f"{path} has the columns of --chi-dn thresholds {extra or 'none beyond the first'}; "
            f"this run asks for --chi-dn {','.join(map(str, chis))} "
            f"(columns {list(want[len(results.COLUMNS) :]) or 'none extra'}). Resume with the "
            "table's own --chi-dn, or use another --out (rows are never recomputed in place)."
        )
    if have is not None:
        firsts = {int(r.get("chi_dn", [metric.DEFAULT_CHI_DN])[0]) for r in runs}
        if firsts - {chis[0]}:
            raise ValueError(
                f"{path} holds success_rate at chi = {sorted(firsts)} DN; this run's first "
                f"--chi-dn is {chis[0]}. Use another --out."
            )


def _check_exposure(path: Path, exposure: float, runs: list[dict[str, Any]]) -> None:
    """One table, one exposure: rows are keyed without it (runs before --exposure-x used the
    study's)."""
    from sim.camera.sensor import STUDY_EXPOSURE

    if not path.exists() or not runs:
        return
    had = {float(r.get("sweep", {}).get("exposure", STUDY_EXPOSURE)) for r in runs}
    if any(abs(e - exposure) > 1e-9 * exposure for e in had):
        raise ValueError(
            f"{path} was computed at exposure {sorted(had)}; this run asks for {exposure}. "
            "Use another --out (one table never mixes exposures)."
        )


def _read_runs(out_dir: Path) -> list[dict[str, Any]]:
    p = out_dir / RUNS_NAME
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def run_study(
    sweep: Sweep,
    out_dir: Path,
    *,
    engine: str = "gl",
    quality: str = "standard",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    max_pixels_per_chunk: int = CHUNK_PIXELS,
    on_chunk: Callable[[Chunk, int], None] | None = None,
    chi_dn: tuple[int, ...] = (metric.DEFAULT_CHI_DN,),
) -> RunSummary:
    """Compute every row of ``sweep`` not yet in ``out_dir/success.csv`` and append it.

    ``chi_dn``: thresholds [DN]: ``success_rate`` at the first, a ``success_rate_chi{N}``
    column for each further one. A table is only resumed with the thresholds it has.

    ``on_chunk(chunk, rows_written)`` is called after each chunk is safely on disk (tests use it
    to interrupt a run). Interrupting (Ctrl-C) keeps every finished chunk.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / CSV_NAME
    chi_dn = tuple(int(c) for c in chi_dn)
    if not chi_dn or min(chi_dn) < 1 or len(set(chi_dn)) != len(chi_dn):
        raise ValueError(f"chi thresholds must be distinct integers >= 1 DN, got {chi_dn}")
    existing = results.read_rows(path, repair=True)
    _check_table(existing, engine, quality, path)
    _check_chis(path, chi_dn, _read_runs(out_dir))
    _check_exposure(path, sweep.exposure, _read_runs(out_dir))
    cols = results.columns(chi_dn)
    done = {results.row_key(r) for r in existing}
    todo = list(pending_cases(sweep.cases(), done))
    chunks = plan_chunks(todo, engine, quality, max_pixels_per_chunk, chis=chi_dn)
    rows_todo = sum(len(c.defects) for c in todo)
    images = sum(ch.images for ch in chunks)
    started = time.time()
    t0 = time.perf_counter()
    written = 0

    from tqdm import tqdm

    bar = tqdm(total=images, unit="img", desc="study", disable=not progress, dynamic_ncols=True)

    def collect(chunk: Chunk, rows: list[dict[str, Any]]) -> None:
        nonlocal written
        fresh = [r for r in rows if results.row_key(r) not in done]
        written += results.append_rows(path, fresh, cols)
        done.update(results.row_key(r) for r in fresh)
        bar.update(chunk.images)
        if on_chunk is not None:
            on_chunk(chunk, written)

    try:
        if not chunks:
            pass
        elif workers == 0 and scheduler is None:
            for chunk in chunks:
                collect(chunk, compute_chunk(chunk))
        else:
            _run_on_dask(chunks, collect, workers, scheduler)
    finally:
        bar.close()
        wall = time.perf_counter() - t0
        record = {
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(started)),
            "wall_s": round(wall, 3),
            "engine": engine,
            "quality": quality,
            "chi_dn": list(chi_dn),
            "workers": workers if workers is not None else default_workers(),
            "scheduler": scheduler,
            "sweep": asdict(sweep),
            "rows_total": sweep.row_count,
            "rows_skipped": sweep.row_count - rows_todo,
            "rows_written": written,
            "images_planned": images,
            "complete": written == rows_todo,
            "machine": _machine(),
            "source": _source_version(),
        }
        with (out_dir / RUNS_NAME).open("a") as f:
            f.write(json.dumps(record) + "\n")
    return RunSummary(
        sweep.row_count, sweep.row_count - rows_todo, written, len(chunks), images, wall
    )


def _run_on_dask(
    chunks: list[Chunk],
    collect: Callable[[Chunk, list[dict[str, Any]]], None],
    workers: int | None,
    scheduler: str | None,
) -> None:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers or default_workers(),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            # Its HTTP server always starts; a free loopback port, so two runs never collide.
            dashboard_address="127.0.0.1:0",
        )
    client = Client(cluster if cluster is not None else scheduler)
    try:
        futures = client.map(compute_chunk, chunks, pure=False)
        by_key = {f.key: ch for f, ch in zip(futures, chunks, strict=True)}
        try:
            for fut in as_completed(futures):
                collect(by_key[fut.key], fut.result())
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
