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
    # Feature-major rows written in place (contiguous, no stacking pass); the same operations
    # per feature.  Returned as a [B, M, 9] view.
    feats = np.empty((len(OWN_FEATURES),) + sim.present.shape)
    np.divide(sim.x_m, air.radius_m, out=feats[0])
    np.divide(sim.y_m, air.radius_m, out=feats[1])
    np.subtract(sim.z_m, alt_mid, out=feats[2])
    np.divide(feats[2], alt_half, out=feats[2])
    np.sin(h, out=feats[3])
    np.cos(h, out=feats[4])
    np.subtract(sim.speed_mps, spd_mid, out=feats[5])
    np.divide(feats[5], spd_half, out=feats[5])
    np.divide(z_d, 2 * alt_half, out=feats[6])
    np.divide(s_d, 2 * spd_half, out=feats[7])
    np.divide(h_d, 180.0, out=feats[8])
    np.copyto(feats, 0.0, where=~sim.present)
    return np.moveaxis(feats, 0, -1)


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

        rows = np.arange(b)[:, None, None]

        def rel(values):
            return values[rows, order] - values[..., None]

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
    return obs.astype(np.float32, order="C")
