"""Training: end-to-end smoke run, resume, checkpoints, and the masked GAE / loss semantics."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import functools
import math
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from marl_atc import checkpoint as ckpt
from marl_atc.baselines.checkpoint import REQUIRED_KEYS, load_actor, load_checkpoint
from marl_atc.models import ModelConfig
from marl_atc.rl import keys as K
from marl_atc.sim import ObsSpec
from marl_atc.training import losses, save_checkpoint, train
from marl_atc.training.builders import (
    ADVANTAGE_KEY,
    NET_IN_KEYS,
    VALUE_KEY,
    VALUE_TARGET_KEY,
    Modules,
    build_collector,
    build_env,
    build_loss,
    build_modules,
    wrap_policy,
)
from marl_atc.training.config import (
    ImitationConfig,
    SafetyEvalConfig,
    TrainConfig,
    TrainingConfig,
)
from marl_atc.training.loggers import read_csv_scalar
from marl_atc.training.losses import compute_advantage, masked_normalize
from marl_atc.training.phases import (
    RunContext,
    UpdatePhase,
    periodic_phases_for,
    phases_for,
)

OBS_DIM = 9  # any width works for the hand-made batches
GROUP = K.GROUP


def tiny_config(run_dir: Path, **training) -> TrainConfig:
    cfg = TrainConfig(run_dir=str(run_dir))
    cfg.training = TrainingConfig(**{"n_airspaces": 2, "steps_per_batch": 16, "max_updates": 2,
                                     **training})
    cfg.logger.progress_bar = False
    cfg.checkpoint_every = 1
    return cfg


def csv_rows(run_dir: Path, name: str) -> list[tuple[int, float]]:
    return read_csv_scalar(run_dir, "train", name)


# --------------------------------------------------------------------------- end to end

def test_tiny_run_writes_checkpoints_and_log(tmp_path):
    summary = train(tiny_config(tmp_path))
    assert summary["counters"]["updates"] == 2
    assert summary["counters"]["frames"] == 2 * 2 * 16
    for name in ("loss_objective", "loss_critic", "loss_entropy", "entropy"):
        rows = csv_rows(tmp_path, name)
        assert [step for step, _ in rows] == [1, 2]
        assert all(math.isfinite(v) for _, v in rows)
    assert (tmp_path / "last.pt").is_file() and (tmp_path / "final.pt").is_file()
    state = load_checkpoint(tmp_path / "final.pt")
    assert state["format_version"] == 1
    assert set(REQUIRED_KEYS) <= set(state)
    assert state["counters"]["updates"] == 2
    assert state["config"]["obs"] == ObsSpec().to_dict()
    assert "n_intruders" not in state["config"]["sim"]
    assert state["config"]["density"] == state["config"]["sim"]["traffic"]["density"]
    actor, config = load_actor(tmp_path / "final.pt")
    assert not actor.training and config["model"]["layer"] == "gat"


def test_same_seed_same_weights_and_caller_rng_untouched(tmp_path):
    """Training is reproducible from its seed and leaves the caller's torch RNG as it was."""
    torch.manual_seed(123)
    before = torch.get_rng_state()
    a = load_checkpoint(train(tiny_config(tmp_path / "a"))["final_checkpoint"])
    assert torch.equal(torch.get_rng_state(), before)
    torch.manual_seed(999)      # a different caller state must not matter
    b = load_checkpoint(train(tiny_config(tmp_path / "b"))["final_checkpoint"])
    for k, v in a["actor"].items():
        assert torch.equal(b["actor"][k], v), k
    other = tiny_config(tmp_path / "c")
    other.seed = 1
    c = load_checkpoint(train(other)["final_checkpoint"])
    assert any(not torch.equal(c["actor"][k], v) for k, v in a["actor"].items())


@pytest.mark.parametrize("algorithm", ["a2c", "ppo"])
def test_training_on_the_collector_buffer_equals_training_on_copies(tmp_path, algorithm):
    """The loop trains on the collector's own buffer (``reuse_batch``), adding keys to it and
    rescaling its rewards: the same weights as on a copy of every batch, also when episodes
    end inside a batch (step_limit 10)."""
    from marl_atc.training import builders

    weights = []
    real = builders.build_collector
    for reuse in (True, False):
        cfg = tiny_config(tmp_path / str(reuse), algorithm=algorithm, max_updates=3,
                          anchor_kl_coef=0.1, reward_scale=0.1)
        cfg.sim.traffic.step_limit = 10
        with mock.patch.object(builders, "build_collector", functools.partial(
                lambda c, e, p, reuse_batch=False, forced=False: real(c, e, p, forced),
                forced=reuse)):
            train(cfg)
        weights.append(load_checkpoint(tmp_path / str(reuse) / "final.pt")["actor"])
    for name, value in weights[0].items():
        assert torch.equal(value, weights[1][name]), name


def test_ppo_tiny_run(tmp_path):
    summary = train(tiny_config(tmp_path, algorithm="ppo", ppo_epochs=2, ppo_minibatches=2,
                                max_updates=1))
    assert math.isfinite(summary["last_metrics"]["loss_objective"])


def test_resume_continues_counters_and_log(tmp_path):
    train(tiny_config(tmp_path))
    with pytest.raises(FileExistsError, match="resume=true"):
        train(tiny_config(tmp_path))
    cfg = tiny_config(tmp_path, max_updates=3)
    cfg.resume = True
    summary = train(cfg)
    assert summary["counters"]["updates"] == 3
    assert summary["counters"]["frames"] == 3 * 2 * 16
    assert [s for s, _ in csv_rows(tmp_path, "loss_objective")] == [1, 2, 3]


def test_init_from_warm_starts_networks_not_counters(tmp_path):
    """``training.init_from``: a new run starts from another run's actor and critic (an exported
    checkpoint works too), with fresh counters; a mismatched model or a missing file is an
    error naming the problem."""
    from marl_atc.checkpoint import export_policy

    train(tiny_config(tmp_path / "a", max_updates=1))
    src = export_policy(tmp_path / "a" / "final.pt", tmp_path / "a.pt")
    cfg = tiny_config(tmp_path / "b", init_from=str(src), lr_actor=1e-12, lr_critic=1e-12)
    summary = train(cfg)
    assert summary["counters"]["updates"] == 2
    before, after = load_checkpoint(src), load_checkpoint(tmp_path / "b" / "final.pt")
    for net in ("actor", "critic"):
        for k, v in before[net].items():
            # Adam moves each weight by at most ~lr per update: the loaded weights stay.
            assert torch.allclose(after[net][k], v, atol=1e-9), (net, k)
    # Observation widening (K = 0 -> 1): old input columns kept, the new ones start at zero.
    wide = tiny_config(tmp_path / "w", init_from=str(src), lr_actor=1e-12, lr_critic=1e-12)
    wide.obs = ObsSpec(n_intruders=1)
    train(wide)
    w_src = before["actor"]["embed.0.weight"]
    w_new = load_checkpoint(tmp_path / "w" / "final.pt")["actor"]["embed.0.weight"]
    assert w_new.shape[1] == w_src.shape[1] + 7
    assert torch.allclose(w_new[:, :w_src.shape[1]], w_src, atol=1e-9)
    assert w_new[:, w_src.shape[1]:].abs().max() < 1e-9
    gcn = tiny_config(tmp_path / "c", init_from=str(src))
    gcn.model = ModelConfig(layer="gcn")
    with pytest.raises(ValueError, match="init_from.*does not fit"):
        train(gcn)
    with pytest.raises(ValueError, match="init_from: checkpoint not found"):
        train(tiny_config(tmp_path / "d", init_from=str(tmp_path / "nope.pt")))


def test_fresh_start_drops_rows_of_a_run_killed_before_its_first_checkpoint(tmp_path):
    train(tiny_config(tmp_path, max_updates=2))
    (tmp_path / "last.pt").unlink()
    (tmp_path / "final.pt").unlink()
    train(tiny_config(tmp_path, max_updates=1))
    assert [s for s, _ in csv_rows(tmp_path, "loss_objective")] == [1]


def test_resume_trims_rows_logged_after_last_checkpoint(tmp_path):
    cfg = tiny_config(tmp_path, max_updates=3)
    cfg.checkpoint_every = 2
    train(cfg)
    # Simulate a kill after update 3 was logged but before any later checkpoint: last.pt is
    # the one written at update 2.
    (tmp_path / "final.pt").unlink()
    state = load_checkpoint(tmp_path / "last.pt")
    state["counters"]["updates"] = 2
    save_checkpoint(tmp_path / "last.pt", state)
    cfg.resume = True
    train(cfg)
    assert [s for s, _ in csv_rows(tmp_path, "loss_objective")] == [1, 2, 3]


# --------------------------------------------------------------------------- phases

def phase_context(budget_updates: int, calls: list, updates: int = 0) -> RunContext:
    """A :class:`RunContext` after ``updates`` updates whose operations only record their calls
    in ``calls``: an update counts one, the budget is ``budget_updates`` updates."""
    counters = {"updates": updates}

    def update(actor_lr: float) -> dict[str, float]:
        calls.append(("update", actor_lr))
        counters["updates"] += 1
        return {}

    return RunContext(cfg=TrainConfig(), modules=None, logger=None, notes=[], counters=counters,
                      update=update, budget_reached=lambda: counters["updates"] >= budget_updates,
                      ensure_anchor=lambda: calls.append(("anchor",)),
                      pause=lambda seconds: calls.append(("pause", seconds)))


def test_update_phases_run_on_the_context_until_their_end_or_the_budget():
    """Phases see the run only through their context: a warm-up phase asks for updates with
    the actor's learning rate 0 until its end (True: finished), the RL phase until the budget
    (False: stopped); each freezes the anchor first."""
    calls: list = []
    ctx = phase_context(5, calls)
    assert UpdatePhase("critic_warmup", 0.0, 3).run(ctx) is True
    assert calls == [("anchor",), *[("update", 0.0)] * 3]
    calls.clear()
    assert UpdatePhase("a2c", 3e-4).run(ctx) is False
    assert calls == [("anchor",), ("update", 3e-4), ("update", 3e-4)]
    assert ctx.counters["updates"] == 5


def test_every_phase_has_both_hooks_of_the_protocol():
    """One protocol: the scheduled phases have the do-nothing ``after_update``, the safety
    evaluation the do-nothing ``run`` and an ``after_update`` that acts only when due."""
    cfg = TrainConfig()
    cfg.training = TrainingConfig(critic_warmup_updates=2,
                                  imitation=ImitationConfig(rounds=1, expert="nominal"),
                                  safety_eval=SafetyEvalConfig(every=2))
    scheduled, periodic = phases_for(cfg), periodic_phases_for(cfg)
    assert [p.name for p in scheduled] == ["imitation", "critic_warmup", "a2c"]
    assert [p.name for p in periodic] == ["safety_eval"]
    assert [p.checkpoint_after for p in (*scheduled, *periodic)] == [True, False, False, False]
    calls: list = []
    ctx = phase_context(0, calls, updates=3)            # the safety evaluation is not due
    assert all(p.after_update(ctx) == {} for p in (*scheduled, *periodic))
    assert periodic[0].run(ctx) is True and calls == []
    assert [periodic[0].due(k) for k in (1, 2, 3, 4)] == [False, True, False, True]


def test_training_modules_import_no_circle():
    """No two modules of ``marl_atc.training`` import each other, directly or round a loop,
    counting every import (lazy, in functions, and under TYPE_CHECKING)."""
    import ast

    package = Path(ckpt.__file__).parent / "training"
    graph: dict[str, set[str]] = {}
    for path in package.glob("*.py"):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                names |= {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
            elif isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
        graph[path.stem] = {n.split(".")[2] for n in names
                            if n.startswith("marl_atc.training.") and n.count(".") == 2}
    graph = {m: {d for d in deps if d in graph and d != m} for m, deps in graph.items()}

    def reaches(start: str, goal: str, seen: set[str]) -> bool:
        return any(d == goal or (d not in seen and reaches(d, goal, seen | {d}))
                   for d in graph[start])

    assert "trainer" not in graph["phases"]
    circles = sorted(m for m in graph if reaches(m, m, {m}))
    assert not circles, {m: sorted(graph[m]) for m in circles}


# --------------------------------------------------------------------------- checkpoints

def test_failed_write_keeps_old_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "last.pt"
    save_checkpoint(path, {"format_version": 1, "value": torch.tensor([1.0])})

    def dying_save(obj, f):
        f.write(b"partial garbage")
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(ckpt.torch, "save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, {"format_version": 1, "value": torch.tensor([2.0])})
    monkeypatch.undo()
    assert torch.load(path, weights_only=True)["value"].item() == 1.0
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]  # no temp file left behind


def test_load_actor_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_actor(tmp_path / "missing.pt")
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(ValueError, match="garbage.pt.*(not a marl_atc checkpoint|corrupt)"):
        load_actor(garbage)
    train(tiny_config(tmp_path / "run", max_updates=1))
    good = (tmp_path / "run" / "final.pt").read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match="truncated.pt"):
        load_actor(truncated)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(ValueError, match="other.pt is not a marl_atc checkpoint"):
        load_actor(other)
    future = tmp_path / "future.pt"
    torch.save({"format_version": 99}, future)
    with pytest.raises(ValueError, match="format_version"):
        load_actor(future)


# --------------------------------------------------------------------------- GAE and masks

class FirstFeatureValue(nn.Module):
    """A critic stub: V = observation[..., 0], so the test controls every value."""

    def forward(self, observation, mask, adj_all, adj_c1, adj_c2):
        return observation[..., :1]


def stub_modules() -> Modules:
    real = build_modules(ModelConfig(), OBS_DIM, 7)
    critic = TensorDictModule(FirstFeatureValue(), in_keys=NET_IN_KEYS, out_keys=[VALUE_KEY])
    return Modules(real.actor_net, real.critic_net, real.policy, critic)


def slot_td(shape, obs0, mask) -> TensorDict:
    m = shape[-1]
    obs = torch.zeros(*shape, OBS_DIM)
    obs[..., 0] = torch.as_tensor(obs0, dtype=torch.float32)
    return TensorDict({
        "observation": obs, "mask": torch.as_tensor(mask),
        "action_mask": torch.ones(*shape, 7, dtype=torch.bool),
        "adj_all": torch.zeros(*shape, m, dtype=torch.bool),
        "adj_c1": torch.zeros(*shape, m, dtype=torch.bool),
        "adj_c2": torch.zeros(*shape, m, dtype=torch.bool)}, batch_size=shape)


def handmade_batch(reward, terminated, truncated, value, next_value, mask, next_mask):
    """One airspace, T steps, M slots: the inputs are [T, M] nested lists."""
    t, m = len(reward), len(reward[0])
    shape = (1, t, m)

    def col(x, dtype=torch.float32):
        return torch.as_tensor(x, dtype=dtype).view(*shape, 1)

    nxt = slot_td(shape, [next_value], [next_mask])
    term, trunc = col(terminated, torch.bool), col(truncated, torch.bool)
    nxt.update({"reward": col(reward), "terminated": term, "truncated": trunc,
                "done": term | trunc})
    td = TensorDict({GROUP: slot_td(shape, [value], [mask]),
                     "next": TensorDict({GROUP: nxt}, batch_size=(1, t))},
                    batch_size=(1, t), names=[None, "time"])
    td.set(K.ACTION_KEY, torch.zeros(shape, dtype=torch.long))
    return td


def test_gae_truncated_bootstraps_terminated_does_not():
    # Handmade next states need not match the following root states (they are not a real
    # rollout), so the critic must be called on both: value_pass="torchrl".
    training = TrainingConfig(gamma=0.9, gae_lambda=0.8, normalize_advantage=False,
                              value_pass="torchrl")
    loss = build_loss(training, stub_modules())
    # slot 0 terminates, slot 1 is truncated, slot 2 is empty; V(s) = 2, V(s') = 10.
    td = handmade_batch(reward=[[1.0, 1.0, 5.0]], terminated=[[True, False, False]],
                        truncated=[[False, True, False]], value=[[2.0, 2.0, 7.0]],
                        next_value=[[10.0, 10.0, 7.0]], mask=[[True, True, False]],
                        next_mask=[[True, True, False]])
    compute_advantage(loss, td, training)
    adv = td.get(ADVANTAGE_KEY).flatten().tolist()
    target = td.get(VALUE_TARGET_KEY).flatten().tolist()
    assert adv == pytest.approx([1.0 - 2.0, 1.0 + 0.9 * 10.0 - 2.0, 0.0])
    assert target == pytest.approx([1.0, 1.0 + 0.9 * 10.0, 0.0])


def test_gae_recursion_stops_at_slot_reuse():
    # Handmade next states need not match the following root states (they are not a real
    # rollout), so the critic must be called on both: value_pass="torchrl".
    training = TrainingConfig(gamma=0.9, gae_lambda=0.8, normalize_advantage=False,
                              value_pass="torchrl")
    loss = build_loss(training, stub_modules())
    # One slot over 4 steps: aircraft A (steps 0-1, exits at 1), empty (2), aircraft B (3).
    td = handmade_batch(reward=[[1.0], [2.0], [50.0], [3.0]],
                        terminated=[[False], [True], [False], [False]],
                        truncated=[[False]] * 4, value=[[1.0], [1.0], [9.0], [1.0]],
                        next_value=[[1.0], [0.0], [1.0], [4.0]],
                        mask=[[True], [True], [False], [True]],
                        next_mask=[[True], [False], [True], [True]])
    compute_advantage(loss, td, training)
    adv = td.get(ADVANTAGE_KEY).flatten().tolist()
    d0, d1, d3 = 1.0 + 0.9 * 1.0 - 1.0, 2.0 - 1.0, 3.0 + 0.9 * 4.0 - 1.0
    assert adv == pytest.approx([d0 + 0.9 * 0.8 * d1, d1, 0.0, d3])


def test_masked_normalize_ignores_absent_slots():
    x = torch.tensor([[1.0, 2.0, 3.0, 1e6], [4.0, 5.0, -1e6, 6.0]]).unsqueeze(-1)
    mask = torch.tensor([[True, True, True, False], [True, True, False, True]])
    y = masked_normalize(x, mask)
    assert torch.all(y[~mask] == 0)
    present = y[mask]
    assert present.mean().item() == pytest.approx(0.0, abs=1e-6)
    assert present.std().item() == pytest.approx(1.0, abs=1e-5)
    x2 = x.clone()
    x2[~mask] = 123.0
    assert torch.equal(masked_normalize(x2, mask), y)


@pytest.fixture(scope="module")
def rollout_batch():
    torch.manual_seed(0)
    cfg = TrainConfig()
    env = build_env(cfg, seed=0)  # one airspace, 20 slots, <= 10 aircraft
    modules = build_modules(cfg.model, env.obs_dim, 7)
    with torch.no_grad():
        td = env.rollout(6, modules.policy, break_when_any_done=False)
    td.names = [None, "time"]
    return cfg, modules, td


def test_advantage_zero_on_absent_slots(rollout_batch):
    cfg, modules, td = rollout_batch
    td = td.clone()
    mask = td.get(K.MASK_KEY)
    assert (~mask).any() and mask.any()
    compute_advantage(build_loss(cfg.training, modules), td, cfg.training)
    adv = td.get(ADVANTAGE_KEY).squeeze(-1)
    assert torch.all(adv[~mask] == 0)
    assert torch.all(td.get(VALUE_TARGET_KEY).squeeze(-1)[~mask] == 0)
    assert adv[mask].abs().sum() > 0


@pytest.mark.parametrize("algorithm", ["a2c", "ppo"])
def test_loss_ignores_absent_slots(rollout_batch, algorithm):
    cfg, modules, td = rollout_batch
    training = TrainingConfig(algorithm=algorithm)
    loss = build_loss(training, modules)
    base = compute_advantage(loss, td.clone(), training)
    out1 = loss(base.clone())
    poked = base.clone()
    absent = ~poked.get(K.MASK_KEY)
    for key, value in ((ADVANTAGE_KEY, 1e3), (VALUE_TARGET_KEY, -1e3), (K.ACTION_KEY, 3),
                       (("aircraft", "action_log_prob"), -20.0)):
        tensor = poked.get(key).clone()
        tensor[absent] = value
        poked.set(key, tensor)
    out2 = loss(poked)
    for name in ("loss_objective", "loss_critic", "loss_entropy"):
        assert torch.isfinite(out1[name])
        assert out2[name].item() == pytest.approx(out1[name].item(), rel=1e-6, abs=1e-7)
    # The same poke on present slots does change the loss (the check above is not vacuous).
    adv = base.get(ADVANTAGE_KEY).clone()
    adv[~absent] += 1e3
    base.set(ADVANTAGE_KEY, adv)
    assert loss(base)["loss_objective"].item() != pytest.approx(out1["loss_objective"].item())


@pytest.mark.parametrize("algorithm", ["a2c", "ppo"])
def test_anchor_kl_from_the_loss_actor_pass_equals_a_second_pass(rollout_batch, algorithm):
    """With the KL anchor on, one update step takes the anchor KL from the logits of the
    loss's own actor pass: the same loss values as a separate actor pass, and the same
    parameter step up to float rounding."""
    cfg, modules, td = rollout_batch
    training = TrainingConfig(algorithm=algorithm, anchor_kl_coef=0.5)
    anchor = copy.deepcopy(modules.actor_net).requires_grad_(False)
    with torch.no_grad():       # an anchor away from the actor, so the KL is not 0
        for p in anchor.parameters():
            p.add_(0.05 * torch.randn_like(p))
    steps = []
    for fused in (True, False):
        mods = copy.deepcopy(modules)
        loss = build_loss(training, mods)
        batch = compute_advantage(loss, td.clone(), training, anchor)
        opt = torch.optim.SGD([*mods.actor_net.parameters(), *mods.critic_net.parameters()],
                              lr=1.0)
        if fused:
            with losses._outputs_of(mods.actor_net) as outputs:
                loss(batch)
            assert len(outputs) == 1            # TorchRL's loss runs the actor once
            stats = losses._step(loss, opt, mods, batch, 0.5, training.anchor_kl_coef)
        else:    # the separate pass: the anchor term from its own actor forward
            with mock.patch.object(losses, "_outputs_of", lambda net: contextlib.nullcontext([])):
                stats = losses._step(loss, opt, mods, batch, 0.5, training.anchor_kl_coef)
        steps.append((stats, [p.detach().clone() for p in mods.actor_net.parameters()]))
    (fused_stats, fused_params), (ref_stats, ref_params) = steps
    assert fused_stats["loss_anchor"] > 0
    for name in ("loss_anchor", "loss_objective", "loss_total"):
        assert fused_stats[name] == ref_stats[name]
    assert fused_stats["grad_norm_actor"] == pytest.approx(ref_stats["grad_norm_actor"],
                                                           rel=1e-5)
    for a, b in zip(fused_params, ref_params, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_wrap_policy_samples_only_allowed_actions():
    modules = build_modules(ModelConfig(layer="gcn"), OBS_DIM, 7)
    td = slot_td((1, 4), [[0.0] * 4], [[True, True, False, False]])
    allowed = torch.zeros(1, 4, 7, dtype=torch.bool)
    allowed[..., 0] = True
    allowed[0, 1] = True
    td.set("action_mask", allowed)
    root = TensorDict({GROUP: td}, batch_size=[1])
    policy = wrap_policy(modules.actor_net)
    for _ in range(5):
        out = policy(root.clone())
        assert out.get(K.ACTION_KEY)[0, 0].item() == 0  # only action 0 allowed there
        assert torch.isfinite(out.get(("aircraft", "action_log_prob"))).all()


def test_episode_tracker_counts_noop_crashes():
    # Under the no-action policy every training pair collides (model.md §4): 30 crashed aircraft,
    # 15 collisions per episode; the tracker must see exactly that across batch boundaries.
    from marl_atc.training.loggers import EpisodeTracker

    env = build_env(TrainConfig(training=TrainingConfig(n_airspaces=2)), seed=11)
    tracker = EpisodeTracker(2, crash_reward=-100.0)
    td = env.reset()
    steps = []
    while len(tracker.finished) < 2:
        td.set(K.ACTION_KEY, torch.zeros(2, env.n_slots, dtype=torch.long))
        td = env.step(td)
        steps.append(td)
        if len(steps) == 7:  # feed [B, 7] batches, as a collector would
            tracker.update(torch.stack(steps, dim=1))
            steps = []
        td = env.step_mdp(td)
        if td.get("done").any():
            td.set("_reset", td.get("done").clone())
            td = env.reset(td)
    for episode in tracker.finished[:2]:
        assert episode["aircraft_per_episode"] == 30
        assert episode["crashed_aircraft_per_episode"] == 30
        assert episode["crash_events_per_episode"] == 15
        assert episode["episode_return_per_aircraft"] < -90


def test_export_policy_is_small_and_evaluates(tmp_path):
    """An exported checkpoint loads as an actor with the same weights, without the optimiser."""
    import torch

    from marl_atc.baselines.checkpoint import load_actor
    from marl_atc.checkpoint import export_policy, save_checkpoint
    from marl_atc.models import make_actor_net

    net = make_actor_net(9, layer="gcn")
    opt = torch.optim.Adam(net.parameters())
    net(torch.zeros(1, 2, 9), torch.ones(1, 2, dtype=torch.bool),
        *(torch.zeros(1, 2, 2, dtype=torch.bool),) * 3).sum().backward()
    opt.step()
    state = {"format_version": 1, "actor": net.state_dict(), "critic": {},
             "optimizer": opt.state_dict(), "rng": {"torch": torch.get_rng_state()},
             "config": {"model": {"layer": "gcn"}, "sim": {"n_intruders": 0}, "seed": 0},
             "counters": {"updates": 1}, "actor_spec": {"obs_dim": 9, "n_actions": 7}}
    src = save_checkpoint(tmp_path / "final.pt", state)
    dst = export_policy(src, tmp_path / "gcn_seed0.pt")
    assert dst.stat().st_size < src.stat().st_size
    actor, cfg = load_actor(dst)
    for k, v in net.state_dict().items():
        assert torch.equal(actor.state_dict()[k], v)
    assert cfg["model"]["layer"] == "gcn"
    labelled = export_policy(src, tmp_path / "gcn-x_seed0.pt", variant="x")
    from marl_atc.baselines import load_learned_policy
    assert load_learned_policy(labelled)[0].name == "GCN-x"
    assert load_learned_policy(dst)[0].name == "GCN"


# --------------------------------------------------------------------------- imitation phase

def test_imitation_loss_matches_manual_cross_entropy():
    """Masked CE over weighted entries only; disallowed actions get no probability."""
    from marl_atc.training.imitation import LABEL_KEY, NOMINAL_KEY, WEIGHT_KEY, imitation_loss

    logits = torch.tensor([[[2.0, 1.0, 0.0, 0, 0, 0, 0], [0.0, 3.0, 0, 0, 0, 0, 0]]])

    class Fixed(nn.Module):
        def forward(self, obs, mask, a, b, c):
            return logits

    amask = torch.ones(1, 2, 7, dtype=torch.bool)
    amask[0, 0, 2:] = False                        # slot 0 may only take 0 or 1
    g = TensorDict({"observation": torch.zeros(1, 2, 9), "mask": torch.ones(1, 2, dtype=bool),
                    "adj_all": torch.zeros(1, 2, 2, dtype=bool),
                    "adj_c1": torch.zeros(1, 2, 2, dtype=bool),
                    "adj_c2": torch.zeros(1, 2, 2, dtype=bool), "action_mask": amask,
                    LABEL_KEY[1]: torch.tensor([[1, 0]]),
                    WEIGHT_KEY[1]: torch.tensor([[True, False]])}, batch_size=[1, 2])
    loss, acc = imitation_loss(Fixed(), g)
    ce0 = -math.log(math.exp(1.0) / (math.exp(2.0) + math.exp(1.0)))
    assert float(loss) == pytest.approx(ce0, rel=1e-6)
    assert acc == 0.0                                # argmax of slot 0 is action 0, label 1
    # avoidance weighting: slot 1 counted, its label (0) differs from the nominal action (1)
    g.set(WEIGHT_KEY[1], torch.tensor([[True, True]]))
    g.set(NOMINAL_KEY[1], torch.tensor([[1, 1]]))
    ce1 = -math.log(1.0 / (math.exp(3.0) + 6.0))
    loss, acc = imitation_loss(Fixed(), g, avoidance_weight=3.0)
    assert float(loss) == pytest.approx((ce0 + 3.0 * ce1) / 4.0, rel=1e-6)
    assert acc == 0.0
    # a planner's own choice (slot 0) counts override_weight times on top
    from marl_atc.training.imitation import OVERRIDE_KEY

    g.set(OVERRIDE_KEY[1], torch.tensor([[True, False]]))
    loss, _ = imitation_loss(Fixed(), g, avoidance_weight=3.0, override_weight=5.0)
    assert float(loss) == pytest.approx((5.0 * ce0 + 3.0 * ce1) / 8.0, rel=1e-6)


def test_compact_moves_present_aircraft_first_with_their_graph():
    from marl_atc.training.imitation import _compact, concat_records

    present = np.array([[False, True, False, True], [True, False, False, False]])
    obs = torch.arange(2 * 4, dtype=torch.float32).view(2, 4, 1)
    adj = torch.zeros(2, 4, 4, dtype=torch.bool)
    adj[0, 1, 3] = adj[0, 3, 1] = True
    rec = TensorDict({"observation": obs, "adj_all": adj,
                      "action_mask": torch.ones(2, 4, 7, dtype=torch.bool)}, batch_size=[2, 4])
    out = _compact(rec, present)
    assert out.shape == (2, 2)
    assert out["observation"][0, :, 0].tolist() == [1.0, 3.0]     # slots 1, 3 of airspace 0
    assert out["observation"][1, 0, 0].item() == 4.0
    assert out["adj_all"][0].tolist() == [[False, True], [True, False]]
    both = concat_records([out, _compact(rec, np.ones((2, 4), bool))])
    assert both.shape == (4, 4)
    assert both["action_mask"][:2, 2:].all() and not both["adj_all"][:2, 2:].any()


def test_expert_round_labels_are_the_expert_trajectory():
    """Round 0 without noise flies the expert: every executed action is its label, and the
    stored states equal those of the expert flying a separate copy of the same airspaces."""
    from marl_atc.baselines import make_policy
    from marl_atc.training.builders import build_env
    from marl_atc.training.imitation import LABEL_KEY, _compact, _pad_slots, collect_round

    cfg = tiny_config(Path("/nonexistent"))
    env = build_env(cfg, seed=5)
    rng = np.random.default_rng(0)
    data = collect_round(env, make_policy("nominal"), None, 30, 0.0, rng)
    assert data.shape[0] == 30 * cfg.training.n_airspaces
    twin = build_env(cfg, seed=5)
    expert = make_policy("nominal")
    expert.reset(twin.sim, [0, 1])
    td = twin.reset()
    for t in range(30):
        acts = expert.act(twin.sim)
        rec = td.get(K.GROUP).select("observation", "adj_c1").clone()
        rec.set(LABEL_KEY[1], torch.from_numpy(np.where(twin.sim.controllable, acts, 0)))
        want = _pad_slots(_compact(rec, twin.sim.present), data.shape[1])
        got = data[t * 2:t * 2 + 2]
        for key in ("observation", "adj_c1", LABEL_KEY[1]):
            assert torch.equal(got.get(key), want.get(key)), (t, key)
        td.set(K.ACTION_KEY, torch.from_numpy(acts))
        _, td = twin.step_and_maybe_reset(td)


def test_collect_round_stores_extra_per_aircraft_arrays_with_its_aircraft():
    """``extra(sim)`` arrays are compacted like the observation: each row keeps its aircraft."""
    from marl_atc.baselines import make_policy
    from marl_atc.training.builders import build_env
    from marl_atc.training.imitation import collect_round

    cfg = tiny_config(Path("/nonexistent"))
    env = build_env(cfg, seed=5)

    def extra(sim):     # each present aircraft's own x, and a per-action flag
        flags = np.zeros(sim.present.shape + (7,), bool)
        flags[..., 3] = sim.present
        return {"own_x": np.where(sim.present, sim.x_m, 0.0), "flag": flags}

    data = collect_round(env, make_policy("nominal"), None, 20, 0.0, np.random.default_rng(0),
                         extra=extra)
    radius = env.sim.config.airspace.radius_m
    present = data.get("mask")
    np.testing.assert_allclose(data.get("own_x")[present].numpy() / radius,
                               data.get("observation")[..., 0][present].numpy(), atol=1e-5)
    assert torch.equal(data.get("flag")[..., 3], present)
    assert not data.get("flag")[..., :3].any()


def test_imitation_phase_then_critic_warmup_then_resume(tmp_path):
    """DAgger rows are logged at steps <= 0 and survive a resume, which does not redo the
    phase; during the critic warm-up only the critic moves."""
    im = ImitationConfig(rounds=2, expert="nominal", steps_per_round=20, epochs=1)

    def run(name, updates, warmup, resume=False):
        cfg = tiny_config(tmp_path / name, max_updates=updates, critic_warmup_updates=warmup)
        cfg.training.imitation = im
        cfg.resume = resume
        return load_checkpoint(train(cfg)["final_checkpoint"])

    one, two = run("a", 1, 1), run("b", 2, 2)
    assert [s for s, _ in csv_rows(tmp_path / "b", "imitation_accuracy")] == [-1, 0]
    for k, v in one["actor"].items():
        assert torch.equal(two["actor"][k], v), k        # a second warm-up update: actor fixed
    assert any(not torch.equal(two["critic"][k], v) for k, v in one["critic"].items())
    three = run("b", 3, 2, resume=True)
    assert [s for s, _ in csv_rows(tmp_path / "b", "imitation_accuracy")] == [-1, 0]
    assert [s for s, _ in csv_rows(tmp_path / "b", "loss_objective")] == [1, 2, 3]
    assert any(not torch.equal(three["actor"][k], v) for k, v in two["actor"].items())
    with pytest.raises(ValueError, match="imitation.expert"):
        ImitationConfig(rounds=1, expert="oracle").validate()


def test_imitation_from_a_checkpoint_expert(tmp_path):
    """A trained policy's checkpoint as the DAgger expert (policy distillation): the run
    imitates it; a missing file is named by validation, after training.init_from; a name that
    is neither a baseline nor a .pt path is refused."""
    teacher = train(tiny_config(tmp_path / "teacher", max_updates=1))["final_checkpoint"]
    cfg = tiny_config(tmp_path / "student", max_updates=1, critic_warmup_updates=1)
    cfg.training.imitation = ImitationConfig(rounds=1, expert=str(teacher), steps_per_round=10,
                                             epochs=2)
    cfg.validate()
    train(cfg)
    assert [s for s, _ in csv_rows(tmp_path / "student", "imitation_accuracy")] == [0]
    cfg.training.imitation.expert = str(tmp_path / "nope.pt")
    with pytest.raises(ValueError, match="training.imitation.expert: checkpoint not found"):
        cfg.validate()
    cfg.training.init_from = str(tmp_path / "missing_start.pt")
    with pytest.raises(ValueError, match="training.init_from: checkpoint not found"):
        cfg.validate()
    with pytest.raises(ValueError, match="or a checkpoint path ending in .pt"):
        ImitationConfig(rounds=1, expert="teacher_checkpoint").validate()


def test_finish_line_says_what_happened(tmp_path, caplog):
    """The quickstart's shape (DAgger, then one critic-only update, which ends no episode):
    the last line names the imitation rounds and samples and the update, and no episode count
    or return; the progress bar shows no return before one has been measured."""
    import logging

    from tqdm.auto import tqdm

    cfg = tiny_config(tmp_path, max_updates=1, critic_warmup_updates=1)
    cfg.training.imitation = ImitationConfig(rounds=2, expert="nominal", steps_per_round=10,
                                             epochs=1)
    with caplog.at_level(logging.INFO, logger="marl_atc.training.trainer"), \
            mock.patch.object(tqdm, "set_postfix") as postfix:
        summary = train(cfg)
    assert summary["counters"]["episodes"] == 0
    line = [r.getMessage() for r in caplog.records if r.getMessage().startswith("finished:")]
    assert len(line) == 1, line
    assert "imitation: 2 DAgger rounds in" in line[0]
    assert "expert-labelled samples" in line[0]
    assert "1 RL update (critic only) in" in line[0]
    assert "episode" not in line[0]
    assert not postfix.called


def test_imitation_env_poisson_traffic_leaves_training_config_alone():
    from marl_atc.training.builders import build_imitation_env as imitation_env

    cfg = tiny_config(Path("/nonexistent"))
    cfg.training.imitation = ImitationConfig(rounds=1, traffic="poisson", density=1.5,
                                             episode_s=600.0, n_airspaces=3)
    env = imitation_env(cfg, seed=1)
    t = env.sim.config.traffic
    assert (t.mode, t.density, t.duration_s, env.n_airspaces) == ("poisson", 1.5, 600.0, 3)
    assert cfg.sim.traffic.mode == "training"
    with pytest.raises(ValueError, match="imitation.traffic"):
        ImitationConfig(traffic="metro").validate()


def test_imitation_only_run_with_zero_rl_updates(tmp_path):
    cfg = tiny_config(tmp_path, max_updates=0)
    cfg.training.imitation = ImitationConfig(rounds=1, expert="nominal", steps_per_round=10,
                                             epochs=1)
    summary = train(cfg)
    assert summary["counters"]["updates"] == 0
    actor, config = load_actor(summary["final_checkpoint"])
    assert config["training"]["imitation"]["rounds"] == 1
    assert [s for s, _ in csv_rows(tmp_path, "imitation_loss")] == [0]


def test_shared_value_pass_equals_torchrl_gae():
    """value_pass="shared" (one critic pass, V(s_{t+1}) taken from the next root state) gives
    TorchRL's GAE, which evaluates root and next states separately - also across airspace
    resets inside the batch (step_limit 5 truncates every airspace twice in 12 steps)."""
    torch.manual_seed(0)
    cfg = TrainConfig()
    cfg.sim.traffic.step_limit = 5
    cfg.training.n_airspaces, cfg.training.steps_per_batch = 3, 12
    env = build_env(cfg, seed=0)
    modules = build_modules(cfg.model, env.obs_dim, 7)
    collector = build_collector(cfg, lambda: env, modules.policy)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch.get(("next", "done")).sum() >= 3
    results = {}
    for value_pass in ("shared", "torchrl"):
        training = dataclasses.replace(cfg.training, value_pass=value_pass)
        td = compute_advantage(build_loss(training, modules), batch.clone(), training)
        results[value_pass] = [td.get(k) for k in (ADVANTAGE_KEY, VALUE_TARGET_KEY,
                                                  ("next", *VALUE_KEY))]
    for shared, reference in zip(results["shared"], results["torchrl"], strict=True):
        torch.testing.assert_close(shared, reference, rtol=1e-5, atol=1e-5)


def test_shaping_and_learning_discounts_must_agree():
    """Potential-based shaping is policy-invariant only for the learner's own discount."""
    cfg = TrainConfig()
    cfg.training.gamma = 0.9
    with pytest.raises(ValueError, match=r"reward.gamma=0.99 must equal training.gamma=0.9"):
        cfg.validate()
    cfg.reward.gamma = 0.9
    cfg.validate()
