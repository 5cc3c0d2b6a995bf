"""Throughput of the avoidance training path (issue 17): the committed recipe beside the fast one.

* ``committed``: ``train/train.py variant=avoid_gat_free`` as committed (its variant over
  ``avoid_gat`` and ``training=avoid_ppo``: clipped PPO on B = 16 airspaces × T = 32 steps,
  4 epochs × 8 minibatches, the KL anchor, ``traffic=poisson_mixed``, GAT with 6 ``cpa_goal``
  intruders), warm-started from the committed checkpoint of seed 0 under ``results/``.
* ``fast``: the same with ``training=avoid_fast`` (``conf/training/avoid_fast.yaml``).

Both configs are composed by Hydra from ``conf/`` exactly as the CLI composes them and run
through ``marl_atc.training.train`` (the public API) in this process, one after the other.  The
periodic safety evaluation is off (its time is not part of the loop's throughput either) and
checkpoints are written only at the end.  Each recipe runs twice, for ``skip`` and for
``skip + window`` decision steps per airspace (whole batches); aircraft-steps/s = the
difference of the two runs' ``counters["aircraft_steps"]`` (present aircraft in the collected
batches) over the difference of their CPU times: the rate of steps ``skip`` to
``skip + window`` of a run, without the setup (env, nets, warm start, checkpoints) and the
first steps of the first episodes, which start empty (a long run flies mostly full
airspaces).  Both recipes are measured on the same steps, so on the same phase of their
episodes.  The end-to-end rate of the longer run (setup and first steps included) and the
machine's load average are in the note; the full run keeps the best of two alternating
repeats.  A phase split (collection, GAE with the anchor's logits, gradient update) of each
recipe comes from ``bench_training.phases_of``.
"""

from __future__ import annotations

import os
import tempfile

from common import ROOT, Result, Timer, check_target, skipped, try_import

SECTION = "avoidance"
#: The two recipes: Hydra overrides on top of ``variant=avoid_gat_free``.
RECIPES = {"committed": [], "fast": ["training=avoid_fast"]}


def compose(overrides: list[str], run_dir: str, updates: int):
    """The ``TrainConfig`` that ``train/train.py variant=avoid_gat_free *overrides`` runs, with
    ``updates`` updates, no safety evaluation, no intermediate checkpoint, the warm-start path
    made absolute (it is relative to the repository)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from omegaconf import OmegaConf

    from marl_atc.training.config import register_configs, train_config_from_dict

    register_configs()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = hydra_compose("train", overrides=[
            "variant=avoid_gat_free", *overrides, f"run_dir={run_dir}",
            f"training.max_updates={updates}", "training.safety_eval.every=0",
            "logger.progress_bar=false", "checkpoint_every=1000000"])
    # train_config_from_hydra, with the warm-start path made absolute before it is checked
    cfg = train_config_from_dict(OmegaConf.to_container(cfg, resolve=True))
    if cfg.training.init_from and not os.path.isabs(cfg.training.init_from):
        cfg.training.init_from = str(ROOT / cfg.training.init_from)
    cfg.validate()
    return cfg


def end_to_end(overrides: list[str], skip: int, window: int) -> dict:
    """CPU and wall seconds and counters of two runs of a recipe: ``skip`` and ``skip +
    window`` decision steps per airspace (rounded up to whole batches)."""
    from marl_atc.training import train

    out = {}
    for key, n_steps in (("short", skip), ("long", skip + window)):
        with tempfile.TemporaryDirectory() as tmp:
            cfg = compose(overrides, tmp, 0)
            updates = -(-n_steps // cfg.training.steps_per_batch)
            cfg.training.max_updates = updates
            with Timer() as t:
                summary = train(cfg)
        out[key] = {"cpu_s": t.cpu, "wall_s": t.wall, "updates": updates,
                    "aircraft_steps": summary["counters"]["aircraft_steps"],
                    "training": cfg.training}
    return out


def _rate(m: dict) -> tuple[float, float, float, int]:
    """(CPU rate, wall rate of the window, end-to-end CPU rate of the long run) in
    aircraft-steps/s, and the window's aircraft-steps."""
    long, short = m["long"], m["short"]
    n = long["aircraft_steps"] - short["aircraft_steps"]
    return (n / max(1e-9, long["cpu_s"] - short["cpu_s"]),
            n / max(1e-9, long["wall_s"] - short["wall_s"]),
            long["aircraft_steps"] / long["cpu_s"], n)


def _settings(t) -> dict:
    return {"algorithm": t.algorithm, "n_airspaces": t.n_airspaces,
            "steps_per_batch": t.steps_per_batch, "ppo_epochs": t.ppo_epochs,
            "ppo_minibatches": t.ppo_minibatches, "max_slots": t.max_slots,
            "anchor_kl_coef": t.anchor_kl_coef}


def run(quick: bool) -> list[Result]:
    mod, why = try_import("marl_atc.training")
    if mod is None or not hasattr(mod, "train"):
        return [skipped(SECTION, "avoidance training aircraft-steps/s",
                        f"marl_atc.training not ready ({why or 'no train()'})")]
    from bench_training import phases_of

    # decision steps per airspace (an episode is 720): skipped, then measured
    skip, window = (64, 128) if quick else (96, 640)
    repeats = 1 if quick else 2
    load0 = os.getloadavg()
    best: dict[str, dict] = {}
    try:
        for _ in range(repeats):            # alternating, so both see the same machine
            for name, overrides in RECIPES.items():
                m = end_to_end(overrides, skip, window)
                if name not in best or _rate(m)[0] > _rate(best[name])[0]:
                    best[name] = m
        split = {}
        for name, overrides in RECIPES.items():
            with tempfile.TemporaryDirectory() as tmp:
                split[name] = phases_of(compose(overrides, tmp, 0), 1 if quick else 2)
    except Exception as exc:  # noqa: BLE001 - a missing checkpoint must not stop the suite
        return [skipped(SECTION, "avoidance training aircraft-steps/s",
                        f"{type(exc).__name__}: {exc}")]
    load1 = os.getloadavg()
    load = (f"load average {load0[0]:.2f} / {load0[1]:.2f} (1 / 5 min) before, "
            f"{load1[0]:.2f} / {load1[1]:.2f} after")
    results = []
    rates = {}
    for name, overrides in RECIPES.items():
        m = best[name]
        cpu_rate, wall_rate, e2e, n_window = _rate(m)
        rates[name] = cpu_rate
        ph = split[name]
        long, short = m["long"], m["short"]
        t = long["training"]
        target, met = check_target("avoidance", cpu_rate) if name == "fast" else (None, None)
        results.append(Result(
            section=SECTION, name=f"avoidance training, {name}", value=cpu_rate,
            unit="aircraft-steps/s", cpu_s=long["cpu_s"] - short["cpu_s"],
            wall_s=long["wall_s"] - short["wall_s"], value_wall=wall_rate,
            target=target, target_met=met,
            note=(f"variant=avoid_gat_free {' '.join(overrides)}".rstrip() + f": updates "
                  f"{short['updates'] + 1}-{long['updates']} of {t.n_airspaces} airspaces × "
                  f"{t.steps_per_batch} steps, {n_window:,} aircraft-steps in "
                  f"{long['cpu_s'] - short['cpu_s']:.1f} s CPU (end to end, setup and first "
                  f"steps included: {e2e:,.0f} aircraft-steps/s); a second batch: "
                  f"{ph['aircraft_steps_per_update']:,.0f} aircraft-steps, collection "
                  f"{ph['collect']:.2f} s, GAE + anchor {ph['gae']:.2f} s, update "
                  f"{ph['update']:.2f} s CPU; {load}"),
            settings={"recipe": name, "overrides": ["variant=avoid_gat_free", *overrides],
                      "skip_steps": skip, "window_steps": window, "repeats": repeats,
                      **_settings(t)}))
    results.append(Result(
        section=SECTION, name="avoidance training, fast / committed",
        value=rates["fast"] / rates["committed"], unit="x",
        note=f"same process, same decision steps {skip}-{skip + window} per airspace; {load}",
        settings={"skip_steps": skip, "window_steps": window, "repeats": repeats}))
    return results
