"""``cell bench tradeoff``: what each engine's quality costs in time and leaves in error.

    cell bench tradeoff --out runs/tradeoff [--quick]

Fixed scenes (both materials; bright-field, view = light = 30 deg, and off-specular, view 30,
light 60; 1 and 15 px/mm; projector and screen emitters; interlaced-xy 0.3 mm regions and 25
craters, so pattern edges and defect slopes are both in the picture) are rendered by every
preset of the fast engine (GL), the numpy reference where it is cheap, and Mitsuba at several
sample counts. Each image is compared with a reference: the mean of two high-sample-count
Mitsuba renders with seeds other than the measured ones (16384 spp on projector scenes, 2048 on
screen scenes, where Mitsuba needs ~20 ms per sample per image here). The two renders' difference
measures the reference's own noise, which is removed from each error in quadrature
(``rel_rmse``; ``rel_rmse_raw`` keeps the plain figure), so a residual noise of the reference is
not charged to the engine under test. Mitsuba is the reference because it is independent of the fast engines (its
own sampling, texture and Fresnel code): measured against it, the fast engine's error includes
its modelling shortcuts, not only its discretisation. Mitsuba renders Smith G and the defects as
a normal map (the cheap path), so here the fast engines run with Smith G and the cheap path too;
the parallax path is checked against the numpy engine by the camera helpers' tests. See sim.study.tradeoff for the error measure and the speed-up rule.

Each engine family runs in its own process, one after the other (Mesa's and Dr.Jit's LLVM never
share a process, and timings do not compete); each render is timed after an untimed warm-up
render of the same scene. Writes DIR/tradeoff.csv, DIR/tradeoff.png, DIR/speedup.csv,
DIR/success_vs_quality.csv and DIR/tradeoff.md.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from functools import partial
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from cell.patterns import study_levels
from sim.camera import plate
from sim.camera.engines import get_engine
from sim.camera.quality import PRESETS, Quality
from sim.camera.scene import MATERIALS, Defects, Lighting, Scene
from sim.camera.sensor import STUDY_EXPOSURE, Sensor
from sim.study import metric, tradeoff

TARGET = 0.01
CONVERGED_FAST = Quality("ss8", 8, True, 64, defect_pitch_mm=0.0125)
GLINTS = Quality("std-d005", 2, True, 64, defect_pitch_mm=0.005)
# Between the presets, aimed at where their error sits (docs/tradeoff/README.md, run 4):
# projector at 15 px/mm: the flat plate is smooth under an exactly prefiltered pattern, one
# sub-sample per pixel suffices; the error is the defect strata (2.5 % at draft's 0.1 mm pitch,
# which is 1 stratum per pixel there), so draft's sub-samples with finer pitches.
FLAT1_D05 = Quality("s1-d05", 1, True, 16, defect_pitch_mm=0.05)
FLAT1_D01 = Quality("s1-d01", 1, True, 16, defect_pitch_mm=0.01)
# screen: standard's 1.4-1.8 % on dielectric scenes is the lobe's Monte Carlo noise (2 x 2 x 64
# samples per pixel), so more lobe samples per sub-sample and fewer sub-samples; metal's floor
# at 1 px/mm needs the sub-samples too (spatial), hence 3 x 3 x 256 (1 px/mm only: at 15 px/mm
# it would cost half of fine).
LOBE512 = Quality("s1-l512", 1, True, 512, defect_pitch_mm=0.05)
SS3_LOBE256 = Quality("s3-l256", 3, True, 256, defect_pitch_mm=0.05)
GEOMETRIES = {"bright": (30.0, 30.0), "off": (30.0, 60.0)}  # (view_deg, light_deg)


def bench_scene(emitter: str, material: str, geometry: str, px_per_mm: float) -> Scene:
    view, light = GEOMETRIES[geometry]
    return Scene(
        material=MATERIALS[material],
        lighting=Lighting("interlaced-xy", 0.3, study_levels("interlaced-xy", 0.3)),
        defects=Defects("crater"),
        view_deg=view,
        light_deg=light,
        px_per_mm=px_per_mm,
        emitter=emitter,  # type: ignore[arg-type]
        exposure=STUDY_EXPOSURE,
    )


def bench_scenes(quick: bool) -> dict[str, Scene]:
    materials = ("metal",) if quick else ("metal", "dielectric")
    scales = (15.0,) if quick else (1.0, 15.0)
    return {
        f"{em}-{mat}-{geo}-{s:g}px": bench_scene(em, mat, geo, s)
        for em in ("projector", "screen")
        for mat in materials
        for geo in GEOMETRIES
        for s in scales
    }


@dataclass(frozen=True)
class Config:
    """One engine set-up: ``preset`` is a quality preset name or ``spp<N>`` for Mitsuba."""

    engine: str
    preset: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    emitters: tuple[str, ...] = ("projector", "screen")
    scales: tuple[float, ...] | None = None  # px/mm it is measured at (None: every scale)

    def measures(self, scene: Scene) -> bool:
        return scene.emitter in self.emitters and (
            self.scales is None or scene.px_per_mm in self.scales
        )


def configs(quick: bool) -> tuple[list[Config], list[Config]]:
    """The measured configurations and the reference renders (two seeds per emitter, averaged;
    their difference measures the reference's own noise, see :func:`run_tradeoff`)."""
    # Smith G and the cheap (normal-map) path, as Mitsuba renders them: like for like.
    gl = {"g": "smith", "full_path": False}
    np_ = {"g": "smith", "path": "cheap"}
    fast = [Config("gl", p, {"quality": p, **gl}) for p in PRESETS]
    # Where the fast engine converges: 8 x 8 supersamples and defects at a 0.0125 mm pitch
    # (projector only: cheap there).
    fast.append(Config("gl", "ss8", {"quality": CONVERGED_FAST, **gl}, ("projector",)))
    # The standard preset with its defects at 0.005 mm: off-specular, the crater walls' glints
    # at 15 px/mm are narrower than the presets' pitches (an explicit Quality, not a preset).
    fast.append(Config("gl", "std-d005", {"quality": GLINTS, **gl}, ("projector",)))
    for q in (FLAT1_D05, FLAT1_D01):
        fast.append(Config("gl", q.name, {"quality": q, **gl}, ("projector",)))
    fast.append(Config("gl", LOBE512.name, {"quality": LOBE512, **gl}, ("screen",)))
    fast.append(Config("gl", SS3_LOBE256.name, {"quality": SS3_LOBE256, **gl}, ("screen",), (1.0,)))
    # numpy only where it is cheap (its screen model costs seconds per image even at draft).
    numpy_ = [Config("numpy", "draft", {"quality": "draft", **np_})]
    numpy_ += [
        Config("numpy", p, {"quality": p, **np_}, ("projector",)) for p in ("standard", "fine")
    ]
    # Mitsuba's screen scenes cost ~20 ms per sample per 180 x 160 image here: fewer counts.
    spp_p = (16, 64, 256, 1024) if quick else (4, 16, 64, 256, 1024, 4096)
    spp_s = (16, 64, 256) if quick else (16, 64, 256, 1024)
    mitsuba = [Config("mitsuba", f"spp{n}", {"spp": n, "seed": 1}, ("projector",)) for n in spp_p]
    mitsuba += [Config("mitsuba", f"spp{n}", {"spp": n, "seed": 1}, ("screen",)) for n in spp_s]
    ref_p, ref_s = (4096, 1024) if quick else (16384, 2048)
    refs = [
        Config("mitsuba", f"ref{ref_p}-{seed}", {"spp": ref_p, "seed": seed}, ("projector",))
        for seed in (7, 8)
    ] + [
        Config("mitsuba", f"ref{ref_s}-{seed}", {"spp": ref_s, "seed": seed}, ("screen",))
        for seed in (7, 8)
    ]
    return [*fast, *numpy_, *mitsuba], refs


# --------------------------------------------------------------------- measuring (subprocess)


def _build(engine: str, kwargs: dict[str, Any]) -> Any:
    kw = dict(kwargs)
    quality = kw.pop("quality", "standard")
    return get_engine(engine, quality, **kw)


def _timed(fn: Any, budget_s: float, most: int = 5, least: int = 3) -> tuple[float, float]:
    """Median wall and CPU seconds of ``fn()`` over repeats: at least ``least`` (unless one
    call takes over 1 s), then until ``budget_s`` is spent, at most ``most``. CPU time is this
    process's, all threads (llvmpipe's and Dr.Jit's workers run in it): steadier than wall
    time on a machine shared with other jobs."""
    walls: list[float] = []
    cpus: list[float] = []
    while (
        not walls
        or (len(walls) < least and walls[-1] < 1.0)
        or (sum(walls) < budget_s and len(walls) < most)
    ):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus)


def _mitsuba_render_only(
    engine: Any, scene: Scene, total_s: float, total_cpu_s: float, budget_s: float
) -> tuple[float, float]:
    """Seconds (wall, CPU) of Mitsuba's render call alone, on a scene loaded once: scene
    building, which a user can amortise over many renders of one scene, is left out, so the
    comparison favours Mitsuba. Slow renders (> 2 s) are not repeated: their end-to-end time
    less the measured build time. np.array forces Dr.Jit's lazy result."""
    from sim.camera.mitsuba_engine import _mitsuba

    mi, _ = _mitsuba(engine.variant)
    t0, c0 = time.perf_counter(), time.process_time()
    loaded = mi.load_dict(engine.scene_dict(mi, scene))
    build_s, build_cpu = time.perf_counter() - t0, time.process_time() - c0
    if total_s > 2.0:
        return max(total_s - build_s, 1e-6), max(total_cpu_s - build_cpu, 1e-6)

    def run() -> None:
        np.array(mi.render(loaded, seed=engine.seed, spp=engine.spp))

    run()
    return _timed(run, budget_s)


def _warm_up(engine: Any, scene: Scene, scenes: Sequence[Scene] = ()) -> None:
    """Compile shaders / JIT kernels on a 1 px/mm copy of the scene, outside any timing; the GL
    engine also compiles every program variant ``scenes`` need (GlEngine.prepare), so that a
    render timed once (over 1 s) does not carry a compile."""
    engine.render(scene.with_(px_per_mm=1.0))
    prepare = getattr(engine, "prepare", None)
    if callable(prepare):
        prepare(list(scenes))


Measured = tuple[str, str, float, float, float, np.ndarray]


def measure(
    cfgs: Sequence[Config], scenes: dict[str, Scene], timed: bool = True, budget_s: float = 0.5
) -> list[Measured]:
    """(scene, preset, seconds per render, CPU seconds per render, seconds end to end, image)
    per config and scene.

    Times are medians of repeats (at least three unless a render takes over a second) after a
    warm-up on a small copy of the scene. For the fast engines both are ``render()`` as a user
    calls it; for Mitsuba the first leaves its scene building out (see
    :func:`_mitsuba_render_only`).
    """
    out = []
    for cfg in cfgs:
        engine = _build(cfg.engine, cfg.kwargs)
        warmed: set[str] = set()
        for name, scene in scenes.items():
            if not cfg.measures(scene):
                continue
            if timed and scene.emitter not in warmed:
                mine = [s for s in scenes.values() if s.emitter == scene.emitter]
                _warm_up(engine, scene, [s for s in mine if cfg.measures(s)])
                warmed.add(scene.emitter)
            t0, c0 = time.perf_counter(), time.process_time()
            image = engine.render(scene)
            t_total, c_total = time.perf_counter() - t0, time.process_time() - c0
            t_render = c_render = math.nan
            if timed:
                if cfg.engine == "mitsuba":
                    t_render, c_render = _mitsuba_render_only(
                        engine, scene, t_total, c_total, budget_s
                    )
                else:
                    t_render, c_render = t_total, c_total
                    if t_total < 1.0:
                        t_render, c_render = _timed(partial(engine.render, scene), budget_s)
                        t_total = t_render
            out.append((name, cfg.preset, t_render, c_render, t_total, image))
        close = getattr(engine, "close", None)
        if callable(close):
            close()
    return out


def success_scenes() -> dict[str, Scene]:
    return {
        f"projector-{mat}-{geo}-{s:g}px": bench_scene("projector", mat, geo, s)
        for mat in ("metal", "dielectric")
        for geo in GEOMETRIES
        for s in (1.0, 5.0, 15.0)
    }


def success_rates(engine: str, quality: str | Quality, g: str) -> list[dict[str, Any]]:
    """Study success rates of a few scenes at one quality (the number users act on)."""
    eng = get_engine(engine, quality, g=g)
    sensor = Sensor(8, ideal=True)
    label = quality if isinstance(quality, str) else quality.name
    rows = []
    for name, scene in success_scenes().items():
        golden = sensor.expose(eng.render(scene.with_(defects=Defects("none"))))
        for d in ("crater", "crack", "colour"):
            s = metric.success(
                golden,
                sensor.expose(eng.render(scene.with_(defects=Defects(d)))),
                area_mm2=plate.defect_area_mm2(d, 0.6),
                px_per_mm=scene.px_per_mm,
            )
            rows.append(
                {
                    "scene": name,
                    "defect": d,
                    "engine": engine,
                    "preset": label,
                    "success_rate": s.success_rate,
                    "diff_pixels": s.diff_pixels,
                }
            )
    return rows


def _in_process(fn: Any, *args: Any) -> Any:
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        return pool.submit(fn, *args).result()


# --------------------------------------------------------------------------------- the bench


def _write_csv(path: Path, rows: Sequence[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def _references(
    refs: Sequence[Config], scenes: dict[str, Scene], out: Path, reuse: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The averaged reference per scene and its noise variance per pixel-channel (from the
    difference of its two seeds: Var(a - b) = 2 s^2, the mean's variance is s^2 / 2). Saved
    under DIR/reference (images and noise.json); ``reuse`` loads them from there instead when
    they are there for every scene and were made by the same reference renders."""
    folder = out / "reference"
    labels = [c.preset for c in refs]
    saved = folder / "noise.json"
    if reuse and saved.exists():
        meta = json.loads(saved.read_text())
        if meta.get("labels") == labels and set(scenes) <= set(meta["var"]):
            return (
                {n: np.load(folder / f"{n}.npy").astype(np.float64) for n in scenes},
                {n: float(meta["var"][n]) for n in scenes},
            )
        print("tradeoff: saved references do not match; rendering them", file=sys.stderr)
    per_scene: dict[str, list[np.ndarray]] = {}
    for name, _, _, _, _, img in _in_process(measure, refs, scenes, False):
        per_scene.setdefault(name, []).append(img.astype(np.float64))
    mean: dict[str, np.ndarray] = {}
    var: dict[str, float] = {}
    folder.mkdir(exist_ok=True)
    for name, (a, b) in per_scene.items():
        mean[name] = 0.5 * (a + b)
        mask = tradeoff.part_mask(scenes[name])
        var[name] = float(np.mean((a[mask] - b[mask]) ** 2)) / 4.0
        np.save(folder / f"{name}.npy", mean[name].astype(np.float32))
    saved.write_text(json.dumps({"labels": labels, "var": var}, indent=1) + "\n")
    return mean, var


def run_tradeoff(
    out: Path,
    quick: bool,
    engines: Sequence[str] = ("gl", "numpy", "mitsuba"),
    reuse_references: bool = False,
) -> int:
    out.mkdir(parents=True, exist_ok=True)
    scenes = bench_scenes(quick)
    cfgs, ref_cfgs = configs(quick)
    log = sys.stderr
    print(f"tradeoff: references {[c.preset for c in ref_cfgs]} on {len(scenes)} scenes", file=log)
    t0 = time.perf_counter()
    refs, ref_var = _references(ref_cfgs, scenes, out, reuse_references)
    print(f"tradeoff: references took {time.perf_counter() - t0:.0f} s", file=log)
    rows: list[dict[str, Any]] = []
    for engine in engines:
        mine = [c for c in cfgs if c.engine == engine]
        print(f"tradeoff: {engine}: {[c.preset for c in mine]}", file=log)
        for name, preset, t, cpu, t_total, img in _in_process(measure, mine, scenes):
            mask = tradeoff.part_mask(scenes[name])
            raw = tradeoff.rel_rmse(img, refs[name], mask)
            ref_mean = float(refs[name][mask].mean())
            noise = math.sqrt(ref_var[name]) / ref_mean
            err = math.sqrt(max(raw**2 - noise**2, 0.0))
            rows.append(
                {
                    "scene": name,
                    "engine": engine,
                    "preset": preset,
                    "time_s": t,
                    "cpu_s": cpu,
                    "total_s": t_total,
                    "rel_rmse": err,
                    "rel_rmse_raw": raw,
                    "ref_noise": noise,
                    "pixels": int(mask.sum()),
                }
            )
            print(
                f"  {name:34s} {engine:8s} {preset:10s} {t * 1e3:9.1f} ms "
                f"(CPU {cpu * 1e3:9.1f} ms)  {100 * err:7.3f} % "
                f"(raw {100 * raw:.3f} %, reference noise {100 * noise:.3f} %)",
                file=log,
            )
    _write_csv(out / "tradeoff.csv", rows)
    tradeoff.plot(rows, out / "tradeoff.png", TARGET)

    sp = tradeoff.speedups(rows, "gl", "mitsuba", TARGET)
    sp_cpu = {r["scene"]: r for r in tradeoff.speedups(rows, "gl", "mitsuba", TARGET, "cpu_s")}
    for r in sp:
        c = sp_cpu.get(r["scene"], {})
        r["gl_cpu_config"] = c.get("gl_config", "")
        r["gl_cpu_s"] = c.get("gl_s", math.nan)
        r["mitsuba_cpu_s"] = c.get("mitsuba_s", math.nan)
        r["speedup_cpu"] = c.get("speedup", math.nan)
    if sp:
        _write_csv(out / "speedup.csv", sp)
    print(f"\nspeed-up of gl over mitsuba at {TARGET:.0%} rel RMSE (per scene):")
    for r in sp:
        print(
            f"  {r['scene']:34s} gl {r['gl_s'] * 1e3:9.1f} ms  mitsuba {r['mitsuba_s'] * 1e3:9.1f} ms"
            f"  x{r['speedup']:.1f} (CPU time: x{r['speedup_cpu']:.1f})"
        )
    for em, goal in (("projector", 10), ("screen", 5)):
        ratios = [r["speedup"] for r in sp if r["emitter"] == em]
        if ratios:
            print(
                f"{em}: median x{statistics.median(ratios):.1f}, min x{min(ratios):.1f} "
                f"(target >= {goal}x)"
            )

    print("\nsuccess rate against quality (projector scenes):", file=log)
    succ: list[dict[str, Any]] = []
    if "gl" in engines:
        for p in PRESETS:
            succ += _in_process(success_rates, "gl", p, "v-cavity")
    converged = Quality(
        "converged", supersample=8, prefilter=True, lobe_samples=256, defect_pitch_mm=0.0125
    )
    succ += _in_process(success_rates, "numpy", converged, "v-cavity")
    _write_csv(out / "success_vs_quality.csv", succ)
    from sim.study.tradeoff_report import markdown

    ref_label = ", ".join(c.preset for c in ref_cfgs)
    (out / "tradeoff.md").write_text(markdown(rows, sp, succ, ref_label, quick) + "\n")
    print((out / "tradeoff.md").read_text())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="benchmarks that print tables (not tests)")
    bench = parser.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    p = bench.add_parser(
        "tradeoff",
        help="time against error of the camera engines",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--quick", action="store_true", help="4 scenes, fewer sample counts")
    p.add_argument(
        "--engines",
        default="gl,numpy,mitsuba",
        help="engines to measure against the Mitsuba reference (default all)",
    )
    p.add_argument(
        "--reuse-references",
        action="store_true",
        help="load DIR/reference (images, noise.json) from an earlier run instead of rendering",
    )
    p.set_defaults(
        func=lambda a: run_tradeoff(a.out, a.quick, tuple(a.engines.split(",")), a.reuse_references)
    )
