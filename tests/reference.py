"""Slow, obviously-right references for the simulation core: the literal 0.1 s integrator of the
reference simulator (docs/model.md §1) and plain-loop pair checks."""

from __future__ import annotations

import math


def wrap180(a: float) -> float:
    a = (a + 180.0) % 360.0 - 180.0
    return 180.0 if a == -180.0 else a


def reference_fly(x, y, z, heading, speed, alt_cmd, speed_cmd, heading_cmd, duration_s,
                  tick_s=0.1, turn_rate_dps=1.5, fpa_deg=7.5, vz0=0.0):
    """Fly one aircraft tick by tick; returns the list of (t, x, y, z, heading) samples.

    Each tick: speed jumps to its command; heading turns the shortest way by at most
    rate·tick; the vertical rate is (z_cmd − z)/tick capped at v·sin(fpa); horizontal speed is
    sqrt(v² − vz²); position advances by the mean of old and new velocity.
    """
    h = heading
    vh = math.sqrt(max(speed * speed - vz0 * vz0, 0.0))
    vx, vy, vz = vh * math.sin(math.radians(h)), vh * math.cos(math.radians(h)), vz0
    out = [(0.0, x, y, z, h)]
    n = int(round(duration_s / tick_s))
    for k in range(1, n + 1):
        v = speed_cmd
        dh = wrap180(heading_cmd - h)
        step = max(-turn_rate_dps * tick_s, min(turn_rate_dps * tick_s, dh))
        h = (h + step) % 360.0
        vz_max = v * math.sin(math.radians(fpa_deg))
        vz_new = max(-vz_max, min(vz_max, (alt_cmd - z) / tick_s))
        vh = math.sqrt(v * v - vz_new * vz_new)
        vx_new, vy_new = vh * math.sin(math.radians(h)), vh * math.cos(math.radians(h))
        x += tick_s * 0.5 * (vx + vx_new)
        y += tick_s * 0.5 * (vy + vy_new)
        z += tick_s * 0.5 * (vz + vz_new)
        vx, vy, vz = vx_new, vy_new, vz_new
        out.append((k * tick_s, x, y, z, h))
    return out


def loop_predicted_depth(sim, b, i, margin=1.0, buffer_z_m=0.0, opening=False):
    """Deepest predicted C2 intrusion of aircraft i: straight-line horizontal CPA within 300 s of
    every other present aircraft still approaching (every one with ``opening``: the CPA of a
    pair that no longer approaches is now), written out per pair (the C2 box grown by
    ``buffer_z_m`` vertically)."""
    air = sim.config.airspace
    worst = 0.0
    for j in range(sim.n_slots):
        if j == i or not sim.present[b, j]:
            continue
        hi, hj = math.radians(sim.heading_deg[b, i]), math.radians(sim.heading_deg[b, j])
        dx, dy = sim.x_m[b, j] - sim.x_m[b, i], sim.y_m[b, j] - sim.y_m[b, i]
        dz = sim.z_m[b, j] - sim.z_m[b, i]
        dvx = sim.speed_mps[b, j] * math.sin(hj) - sim.speed_mps[b, i] * math.sin(hi)
        dvy = sim.speed_mps[b, j] * math.cos(hj) - sim.speed_mps[b, i] * math.cos(hi)
        dvz = sim.vz_mps[b, j] - sim.vz_mps[b, i]
        vv = dvx ** 2 + dvy ** 2
        t = 0.0 if vv == 0 else min(max(-(dx * dvx + dy * dvy) / vv, 0.0), 300.0)
        if t <= 0 and not opening:
            continue
        close = max(math.hypot(dx + t * dvx, dy + t * dvy) / air.c2_radius_m,
                    abs(dz + t * dvz) / (air.c2_half_height_m + buffer_z_m))
        worst = max(worst, min(max(1.0 - close / margin, 0.0), 1.0))
    return worst


def loop_vertical_closing(sim, z_before, flew, b, i, buffer_z_m=100.0):
    """1.0 if aircraft i's own altitude change during the step (``z_before``: the altitudes at
    its start; ``flew``: the same aircraft at both ends) brought it vertically closer to another
    present aircraft that is now horizontally inside R_C2 and within H_C2 + ``buffer_z_m``
    vertically, written out per pair; else 0.0."""
    air = sim.config.airspace
    if not flew[b, i] or sim.z_m[b, i] == z_before[b, i]:
        return 0.0
    for j in range(sim.n_slots):
        if j == i or not sim.present[b, j]:
            continue
        d = math.hypot(sim.x_m[b, j] - sim.x_m[b, i], sim.y_m[b, j] - sim.y_m[b, i])
        now = abs(sim.z_m[b, j] - sim.z_m[b, i])
        unmoved = abs(sim.z_m[b, j] - z_before[b, i])      # had i stayed at its altitude
        if d < air.c2_radius_m and now <= air.c2_half_height_m + buffer_z_m and unmoved > now:
            return 1.0
    return 0.0


# ---------------------------------------------------------------------------- separation
# LoS severity and NMAC events (marl_atc.evaluation.severity / .nmac), written out per pair and
# per step.  The track of a step is the core's closed-form motion (plan_step + position_at, each
# aircraft on its own) from the commands worked out here by hand; the decision instants are the
# recorded core states.

def reference_commands(alt_cmd, speed, heading_cmd, action, air):
    """The commands after ``action`` (docs/model.md §2): one grid step, clamped, heading mod 360."""
    alt = alt_cmd + air.alt_step_m * ((action == 1) - (action == 2))
    spd = speed + air.speed_step_mps * ((action == 3) - (action == 4))
    hdg = heading_cmd + air.heading_step_deg * ((action == 6) - (action == 5))
    return (min(max(alt, air.alt_min_m), air.alt_max_m),
            min(max(spd, air.speed_min_mps), air.speed_max_mps), hdg % 360.0)


def record_history(sim, policy, seeds, n_steps):
    """Fly ``sim`` under ``policy`` for at most ``n_steps`` steps, recording per decision
    instant what the reference loop reads: the state of every present aircraft by
    ``(b, agent_id)``, the core's C2 pairs, the newcomers, and per step who flew it with which
    applied action."""
    import numpy as np

    dt = sim.config.airspace.decision_dt_s

    def state():
        out = {}
        for b in range(sim.n_airspaces):
            for s in range(sim.n_slots):
                if sim.present[b, s]:
                    out[(b, int(sim.agent_id[b, s]))] = tuple(
                        float(getattr(sim, f)[b, s]) for f in (
                            "x_m", "y_m", "z_m", "heading_deg", "alt_cmd_m", "speed_mps",
                            "heading_cmd_deg"))
        return out

    def c2():
        out = set()
        for b in range(sim.n_airspaces):
            for i in range(sim.n_slots):
                for j in range(i + 1, sim.n_slots):
                    if sim.in_c2[b, i, j]:
                        a, c = int(sim.agent_id[b, i]), int(sim.agent_id[b, j])
                        out.add((b, min(a, c), max(a, c)))
        return out

    sim.reset(seeds=seeds)
    policy.reset(sim, seeds)
    first = state()
    hist = {"instants": [dict(t=[float(t) * dt for t in sim.step_count], state=first, c2=c2(),
                              spawned=set(first))], "steps": []}
    for _ in range(n_steps):
        if sim.done.all():
            break
        ids = sim.agent_id.copy()
        before = state()
        res = sim.step(policy.act(sim, None))
        flew = {}
        for b in range(res.was_present.shape[0]):
            for s in range(ids.shape[1]):
                if res.was_present[b, s]:
                    flew[(b, int(ids[b, s]))] = int(res.applied[b, s])
        spawned = {(b, int(sim.agent_id[b, s])) for b in range(sim.n_airspaces)
                   for s in range(sim.n_slots) if res.spawned[b, s]}
        hist["steps"].append(dict(before=before, flew=flew))
        hist["instants"].append(dict(t=[float(t) * dt for t in sim.step_count], state=state(),
                                     c2=c2(), spawned=spawned))
        assert np.all(ids[res.was_present[:, :ids.shape[1]]] >= 0)
    return hist


def _track(s, action, air, times):
    """Positions ``[(x, y, z)]`` at ``times`` of an aircraft flying one step from state ``s``."""
    import numpy as np

    from marl_atc.sim.dynamics import plan_step, position_at

    alt, spd, hdg = reference_commands(s[4], s[5], s[6], action, air)
    one = [np.array([v]) for v in (s[0], s[1], s[2], s[3], alt, spd, hdg)]
    m = plan_step(*one, air)
    x, y, z, _ = position_at(m, np.asarray(times), air)
    return [(float(x[k]), float(y[k]), float(z[k])) for k in range(len(times))]


def loop_separation(hist, air, times, nmac_radius_m, nmac_half_height_m, fine=100):
    """LoS severity events and NMAC events of a recorded history (:func:`record_history`),
    one pair and one step at a time.

    Returns ``(severity, nmac)``: ``severity`` a list of ``(b, id_lo, id_hi, onset_s, end_s,
    min_sep_m, min_sep_norm)``, ``end_s`` NaN for events open at the end; ``nmac`` a list of
    ``(b, id_lo, id_hi, time_s)``.  An NMAC segment is found by checking ``fine`` points
    along each straight 0.1 s segment (and its end points)."""
    R, H = air.c2_radius_m, air.c2_half_height_m

    def inside_c2(d):
        return math.hypot(d[0], d[1]) < R and abs(d[2]) < H

    def norm(d):
        return max(math.hypot(d[0], d[1]) / R, abs(d[2]) / H)

    def in_nmac(d):
        return math.hypot(d[0], d[1]) < nmac_radius_m and abs(d[2]) < nmac_half_height_m

    def delta(p, q):
        return (q[0] - p[0], q[1] - p[1], q[2] - p[2])

    severity, nmac, open_ = [], [], {}
    inside_prev: set = set()
    inst0 = hist["instants"][0]

    def arrivals(inst):
        inside_now = set()
        for key in sorted(inst["c2"] - prev_c2):
            b, a, c = key
            d = delta(inst["state"][(b, a)], inst["state"][(b, c)])
            open_[key] = [inst["t"][b], math.hypot(d[0], d[1]), norm(d)]
        for (b, a), sa in inst["state"].items():
            for (b2, c), sc in inst["state"].items():
                if b2 != b or c <= a or ((b, a) not in inst["spawned"]
                                         and (b, c) not in inst["spawned"]):
                    continue
                if in_nmac(delta(sa, sc)):
                    nmac.append((b, a, c, inst["t"][b]))
                    inside_now.add((b, a, c))
        return inside_now

    prev_c2 = set()
    inside_prev = arrivals(inst0)
    prev_c2 = set(inst0["c2"])
    for step, inst in zip(hist["steps"], hist["instants"][1:], strict=True):
        inside_now = arrivals(inst)
        flew = step["flew"]
        for (b, a) in flew:
            for (b2, c) in flew:
                if b2 != b or c <= a:
                    continue
                s0a, s0c = step["before"][(b, a)], step["before"][(b, c)]
                if math.hypot(s0c[0] - s0a[0], s0c[1] - s0a[1]) > 5000.0 and (b, a, c) not in open_:
                    continue        # 5 km apart: cannot touch the NMAC volume within 5 s
                ta = _track(s0a, flew[(b, a)], air, times)
                tc = _track(s0c, flew[(b, c)], air, times)
                rel = [delta(p, q) for p, q in zip(ta, tc, strict=True)]
                rel[0] = delta(s0a, s0c)
                both = (b, a) in inst["state"] and (b, c) in inst["state"]
                if both:
                    rel[-1] = delta(inst["state"][(b, a)], inst["state"][(b, c)])
                if (b, a, c) in open_:
                    ev = open_[(b, a, c)]
                    for d in rel:
                        if inside_c2(d):
                            ev[1] = min(ev[1], math.hypot(d[0], d[1]))
                            ev[2] = min(ev[2], norm(d))
                was = (b, a, c) in inside_prev
                t0 = inst["t"][b] - air.decision_dt_s
                for k in range(len(rel) - 1):
                    p, q = rel[k], rel[k + 1]
                    hit_at = None
                    for n in range(fine + 1):
                        u = n / fine
                        if in_nmac(tuple(p[e] + u * (q[e] - p[e]) for e in range(3))):
                            hit_at = u
                            break
                    hit = hit_at is not None
                    if hit and not was:
                        nmac.append((b, a, c, t0 + times[k] + hit_at * (times[k + 1] - times[k])))
                    was = hit
                if was and both:
                    inside_now.add((b, a, c))
        for key in sorted(prev_c2 - inst["c2"]):
            onset, min_m, min_norm = open_.pop(key)
            severity.append((*key, onset, inst["t"][key[0]], min_m, min_norm))
        prev_c2 = set(inst["c2"])
        inside_prev = inside_now
    for key, (onset, min_m, min_norm) in open_.items():
        severity.append((*key, onset, math.nan, min_m, min_norm))
    return sorted(severity), sorted(nmac)
