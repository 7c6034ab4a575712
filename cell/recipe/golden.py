"""Golden data of a recipe: one variation model per capture, stored versioned beside the recipe.

Layout of a golden folder (``golden.path`` in the recipe)::

    manifest.json        recipe id/name/version it was taught for, samples, created, version,
                         and per capture: file, image shape, yaw/pitch
    capture-000.npz      VariationModel of capture 0 (mean, std, thresholds)
    ...

The version is a short hash of the models, so a result can name exactly which golden data
judged it. Teaching registers every good image to the first one before averaging, so placement
jitter widens the taught variation instead of blurring the mean.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cell.recipe.schema import Recipe
from cell.vision.compare import CompareSettings
from cell.vision.register import align, register
from cell.vision.variation import ThresholdModel, VariationModel, teach


@dataclass(frozen=True)
class GoldenSet:
    directory: Path
    manifest: dict[str, Any]
    models: tuple[VariationModel, ...]

    @property
    def version(self) -> str:
        return str(self.manifest["version"])

    def problems_for(self, recipe: Recipe, context: dict[str, Any] | None = None) -> list[str]:
        """Why this golden set cannot judge ``recipe`` on a cell whose teach ``context`` (the
        recipe file's hash, the camera and its renderer; :func:`teach_context`) is given."""
        m = self.manifest
        out: list[str] = []
        if context is not None:
            taught = m.get("context") or {}
            changed = sorted(
                k for k in set(context) | set(taught) if context.get(k) != taught.get(k)
            )
            if changed:
                was = ", ".join(f"{k}={taught.get(k)!r}" for k in changed)
                now = ", ".join(f"{k}={context.get(k)!r}" for k in changed)
                out.append(
                    f"golden data at {self.directory} is stale (taught with {was}; the cell now "
                    f"has {now}): reteach with `cell teach --recipe {recipe.name}`"
                )
        if m.get("recipe_id") != recipe.id or m.get("recipe_version") != recipe.version:
            out.append(
                f"golden data at {self.directory} was taught for recipe {m.get('recipe_id')} "
                f"v{m.get('recipe_version')}, not {recipe.id} v{recipe.version}: teach again"
            )
        if len(self.models) != len(recipe.captures):
            out.append(
                f"golden data has {len(self.models)} capture(s), the recipe {len(recipe.captures)}"
            )
        if recipe.golden.version and recipe.golden.version != self.version:
            out.append(f"recipe asks for golden {recipe.golden.version}, found {self.version}")
        return out


def compare_settings_of(recipe: Recipe) -> CompareSettings:
    """The compare's settings from the recipe's detection block (the bands are thresholds_of)."""
    d = recipe.detection
    return CompareSettings(
        min_quality=d.min_quality,
        max_shift_px=d.max_shift_px,
        min_area_px=d.min_area_px,
        strong_dn=d.strong_dn,
        local_shift_px=d.local_shift_px,
    )


def thresholds_of(recipe: Recipe) -> ThresholdModel:
    d = recipe.detection
    return ThresholdModel(
        d.abs_bright, d.abs_dark, d.var_bright, d.var_dark, d.edge_px, d.envelope, d.envelope_dn
    )


def teach_capture(images: list[np.ndarray], thresholds: ThresholdModel) -> VariationModel:
    """A variation model from good images of one capture, registered to the first."""
    first = images[0]
    aligned = [first] + [align(im, register(first, im)) for im in images[1:]]
    return teach(aligned, thresholds)


def recipe_hash(recipe: Recipe) -> str:
    """A short hash of the recipe file as written (any edit makes golden data stale)."""
    if recipe.source is None or not recipe.source.exists():
        return f"{recipe.name}-v{recipe.version}"
    return hashlib.sha256(recipe.source.read_bytes()).hexdigest()[:12]


def directory_in(data_dir: Path, recipe: Recipe) -> Path:
    """Where a cell keeps a recipe's golden set: ``DATA/golden/NAME-vVERSION``."""
    return Path(data_dir) / "golden" / f"{recipe.name}-v{recipe.version}"


def teach_context(recipe: Recipe, camera: dict[str, Any]) -> dict[str, Any]:
    """What golden data is valid for: the recipe file, and the camera (its identity, renderer
    version and settings, as the composition root describes it)."""
    return {"recipe_hash": recipe_hash(recipe), **{f"camera.{k}": v for k, v in camera.items()}}


def save(
    recipe: Recipe,
    models: list[VariationModel],
    directory: Path | None = None,
    context: dict[str, Any] | None = None,
) -> GoldenSet:
    d = directory or recipe.golden_dir()
    d.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha256()
    entries = []
    for i, (model, cap) in enumerate(zip(models, recipe.captures, strict=True)):
        name = f"capture-{i:03d}.npz"
        model.save(d / name)
        digest.update(model.version.encode())
        entries.append(
            {
                "file": name,
                "shape": list(model.shape),
                "yaw_deg": cap.yaw_deg,
                "pitch_deg": cap.pitch_deg,
                "samples": model.samples,
            }
        )
    manifest = {
        "recipe_id": recipe.id,
        "recipe_name": recipe.name,
        "recipe_version": recipe.version,
        "version": digest.hexdigest()[:12],
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "context": context or {},
        "captures": entries,
    }
    tmp = d / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=2))
    tmp.replace(d / "manifest.json")  # the manifest appears last, only when all models are there
    return GoldenSet(d, manifest, tuple(models))


def load(recipe: Recipe, directory: Path | None = None) -> GoldenSet | None:
    """The recipe's golden data, or None where none has been taught."""
    d = directory or recipe.golden_dir()
    path = d / "manifest.json"
    if not path.exists():
        return None
    manifest = json.loads(path.read_text())
    models = tuple(VariationModel.load(d / c["file"]) for c in manifest["captures"])
    return GoldenSet(d, manifest, models)


def directory_of_run(run: Path, recipe: Recipe) -> Path:
    """A shift's golden folder: ``RUN/golden/NAME-vVERSION`` (the cell's data folder layout),
    or ``RUN/golden`` for shifts written before the one-cell layout."""
    d = directory_in(run, recipe)
    return d if (d / "manifest.json").exists() else Path(run) / "golden"
