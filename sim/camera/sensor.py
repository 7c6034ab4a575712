"""The camera's sensor: what turns radiance x exposure into the digital numbers a camera records.

Engines return radiance x exposure in sensor units (1.0 = full scale). The sensor converts to
electrons (full scale = ``full_well_e``), optionally adds seeded shot noise (Poisson) and read
noise (Gaussian, ``read_noise_e`` rms), and quantises to ``bits`` with saturation at full scale:
DN = round(clip(signal, 0, 1) x (2^bits - 1)). The ideal mode (no noise) is what the study uses,
so that two renders of the same plate give the same image and only the defect changes pixels.

Each colour channel is an independent sensor channel: the pattern's monochromatic light already
arrives as linear RGB (cell.patterns.wavelength_to_rgb), the camera's response to it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

# The study's single exposure, fixed a priori (never tuned toward success rates): a Lambertian
# white (albedo 1) under the full irradiance 1 at normal incidence has radiance 1/pi, and the
# camera is exposed so that it reaches 80% of full scale, as a camera set up for diffuse parts
# would be. Specular highlights of the plates (f cos 3.3 at 0 deg and 3.8 at 30 deg for the metal's mirror,
# 10-12x the white) then saturate, as the paper describes.
STUDY_EXPOSURE = 0.8 * math.pi


class Sensor:
    """An 8- or 12-bit sensor. ``ideal=True``: no noise (deterministic); otherwise shot and read
    noise from a generator seeded with ``seed`` (reproducible when a seed is given)."""

    def __init__(
        self,
        bits: int = 8,
        ideal: bool = True,
        full_well_e: float = 10_000.0,
        read_noise_e: float = 5.0,
        seed: int | None = None,
    ) -> None:
        if bits not in (8, 12):
            raise ValueError(f"sensor bits must be 8 or 12, got {bits}")
        if full_well_e <= 0 or read_noise_e < 0:
            raise ValueError("full_well_e must be > 0 and read_noise_e >= 0")
        self.bits = bits
        self.ideal = ideal
        self.full_well_e = float(full_well_e)
        self.read_noise_e = float(read_noise_e)
        self.seed = seed
        self._rng = np.random.default_rng(seed)

    @property
    def max_dn(self) -> int:
        return (1 << self.bits) - 1

    @property
    def dtype(self) -> type[np.unsignedinteger]:
        return np.uint8 if self.bits == 8 else np.uint16

    def expose(self, signal: ArrayLike) -> NDArray[np.unsignedinteger]:
        """Digital numbers of an image of radiance x exposure (1.0 = full scale)."""
        x = np.asarray(signal, dtype=np.float64)
        if not np.all(np.isfinite(x)):
            raise ValueError("sensor input contains NaN or Inf (an engine bug)")
        x = np.clip(x, 0.0, None)
        if not self.ideal:
            # Poisson on a clipped mean: beyond 4x full scale the pixel saturates regardless.
            mean_e = np.minimum(x * self.full_well_e, 4 * self.full_well_e)
            electrons = self._rng.poisson(mean_e).astype(np.float64)
            electrons += self._rng.normal(0.0, self.read_noise_e, x.shape)
            x = electrons / self.full_well_e
        dn = np.rint(np.clip(x, 0.0, 1.0) * self.max_dn)
        return dn.astype(self.dtype)
