"""Per-aircraft observation features, shared by the PettingZoo and TorchRL faces.

Own features (``OWN_FEATURES``, 9): the 8-tuple (x, y, z, h, s, z_diff, s_diff, h_diff) of SPEC
§2, normalised (choice, documented): x, y / radius; z and s centred on the envelope's middle and
scaled by its half-range; heading as (sin, cos) so 0° and 359° are close; z_diff and s_diff by
the envelope's range; h_diff / 180°.

Intruder features (``INTRUDER_FEATURES``, 7 per intruder, K nearest by horizontal distance):
relative east/north/up position / C1 size, relative east/north velocity / (2·v_max), horizontal
distance / R_C1 and a validity flag (0 when fewer than K other aircraft are present).
"""

from __future__ import annotations

import numpy as np

from .config import AirspaceConfig

OWN_FEATURES = ("x", "y", "z", "sin_h", "cos_h", "s", "z_diff", "s_diff", "h_diff")
INTRUDER_FEATURES = ("dx", "dy", "dz", "dvx", "dvy", "dist", "valid")


def obs_dim(n_intruders: int) -> int:
    """Length of one aircraft's observation vector for K = ``n_intruders``."""
    return len(OWN_FEATURES) + len(INTRUDER_FEATURES) * n_intruders


def own_features(sim, air: AirspaceConfig) -> np.ndarray:
    """``[B, M, 9]`` normalised own state (zeros in empty slots)."""
    z_d, s_d, h_d = sim.diffs()
    alt_mid = 0.5 * (air.alt_min_m + air.alt_max_m)
    alt_half = 0.5 * (air.alt_max_m - air.alt_min_m)
    spd_mid = 0.5 * (air.speed_min_mps + air.speed_max_mps)
    spd_half = 0.5 * (air.speed_max_mps - air.speed_min_mps)
    h = np.deg2rad(sim.heading_deg)
    feats = np.stack([sim.x_m / air.radius_m, sim.y_m / air.radius_m,
                      (sim.z_m - alt_mid) / alt_half, np.sin(h), np.cos(h),
                      (sim.speed_mps - spd_mid) / spd_half, z_d / (2 * alt_half),
                      s_d / (2 * spd_half), h_d / 180.0], axis=-1)
    return np.where(sim.present[..., None], feats, 0.0)


def intruder_features(sim, air: AirspaceConfig, k: int) -> np.ndarray:
    """``[B, M, K·7]`` features of each aircraft's K nearest other aircraft."""
    b, m = sim.present.shape
    if k == 0:
        return np.zeros((b, m, 0))
    kk = min(k, m - 1) if m > 1 else 0
    out = np.zeros((b, m, k, len(INTRUDER_FEATURES)))
    if kk > 0:
        hd = sim.hdist_m
        order = np.argsort(hd, axis=-1, kind="stable")[..., :kk]      # [B, M, kk]
        dist = np.take_along_axis(hd, order, axis=-1)
        valid = np.isfinite(dist)

        def rel(values):
            other = np.take_along_axis(values[:, None, :].repeat(m, axis=1), order, axis=-1)
            return other - values[..., None]

        h = np.deg2rad(sim.heading_deg)
        vmax2 = 2.0 * air.speed_max_mps
        cols = [rel(sim.x_m) / air.c1_radius_m, rel(sim.y_m) / air.c1_radius_m,
                rel(sim.z_m) / air.c1_half_height_m, rel(sim.speed_mps * np.sin(h)) / vmax2,
                rel(sim.speed_mps * np.cos(h)) / vmax2,
                np.where(valid, dist, 0.0) / air.c1_radius_m, valid.astype(float)]
        block = np.stack(cols, axis=-1)
        out[:, :, :kk] = np.where(valid[..., None], block, 0.0)
    return out.reshape(b, m, k * len(INTRUDER_FEATURES))


def observations(sim, air: AirspaceConfig, k: int) -> np.ndarray:
    """``[B, M, obs_dim(k)]`` float32 observations of every slot (zeros in empty slots)."""
    obs = own_features(sim, air)
    if k > 0:
        obs = np.concatenate([obs, intruder_features(sim, air, k)], axis=-1)
    return obs.astype(np.float32)
