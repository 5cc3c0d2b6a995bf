"""AirspaceGraphEnv: specs, per-slot semantics, partial resets, seeding, collector, GAE."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs, step_mdp
from torchrl.objectives.value import GAE

from marl_atc.rl import (
    ACTION_KEY,
    ACTION_MASK_KEY,
    ADJ_KEYS,
    DONE_KEY,
    GROUP,
    MASK_KEY,
    OBS_KEY,
    REWARD_KEY,
    TERMINATED_KEY,
    TRUNCATED_KEY,
    AirspaceGraphEnv,
    default_max_slots,
)
from marl_atc.sim import AirspaceConfig, BatchedAirspace, ObsSpec, SimConfig, TrafficConfig


def _cfg(**traffic) -> SimConfig:
    return SimConfig(traffic=TrafficConfig(**traffic))


def _actions(gen: torch.Generator, b: int, m: int) -> torch.Tensor:
    return torch.randint(0, 7, (b, m), generator=gen)


def _run(env: AirspaceGraphEnv, n_steps: int, seed: int = 0) -> TensorDict:
    """Manual rollout with seeded random actions, auto-resetting finished airspaces."""
    gen = torch.Generator().manual_seed(seed)
    td = env.reset()
    out = []
    for _ in range(n_steps):
        td.set(ACTION_KEY, _actions(gen, env.n_airspaces, env.n_slots))
        td, td_next = env.step_and_maybe_reset(td)
        out.append(td)
        td = td_next
    return torch.stack(out, dim=1)


# ---------------------------------------------------------------------- specs and layout
@pytest.mark.parametrize("b", [1, 4])
def test_check_env_specs(b):
    env = AirspaceGraphEnv(n_airspaces=b, seed=0)
    check_env_specs(env)
    assert env.reward_keys == [REWARD_KEY]
    assert env.action_keys == [ACTION_KEY]
    assert set(env.done_keys) == {"done", "terminated", "truncated", DONE_KEY, TERMINATED_KEY,
                                  TRUNCATED_KEY}
    # Auto-reset is driven by the root "_reset"; the nested one is ignored by _reset.
    assert env.reset_keys[0] == "_reset"


@pytest.mark.parametrize("kind", ["basic", "cpa", "cpa_goal"])
def test_observation_spec_is_bounded_and_holds_a_dense_hour(kind):
    """The observation spec carries the finite bounds of the PettingZoo face's space, and an
    hour of 3x Poisson traffic under random actions stays inside it."""
    from torchrl.data import Bounded

    from marl_atc.env import parallel_env

    cfg = SimConfig(traffic=TrafficConfig(mode="poisson", density=3.0, duration_s=3600.0))
    obs = ObsSpec(n_intruders=4, intruder_features=kind)
    env = AirspaceGraphEnv(config=cfg, n_airspaces=2, seed=0, obs=obs)
    spec = env.observation_spec[OBS_KEY]
    assert isinstance(spec, Bounded)
    space = parallel_env(cfg, obs=obs).observation_space("aircraft_0")
    assert torch.equal(spec.space.low[0, 0], torch.from_numpy(space.low))
    assert torch.equal(spec.space.high[0, 0], torch.from_numpy(space.high))
    gen = torch.Generator().manual_seed(0)
    td = env.reset()
    for _ in range(720):
        td.set(ACTION_KEY, _actions(gen, env.n_airspaces, env.n_slots))
        td = env.step(td)["next"]
        assert spec.is_in(td[OBS_KEY])
    assert td[MASK_KEY].sum() > 20                      # a crowded sector at the end


def test_rollout_shapes_and_dtypes():
    b, t = 3, 6
    env = AirspaceGraphEnv(n_airspaces=b, seed=1, obs=ObsSpec(n_intruders=2))
    m, f = env.n_slots, env.obs_dim
    assert m == 20 and f == 9 + 7 * 2
    td = env.rollout(t)
    assert td.batch_size == (b, t)
    expect = {OBS_KEY: ((b, t, m, f), torch.float32), MASK_KEY: ((b, t, m), torch.bool),
              ACTION_MASK_KEY: ((b, t, m, 7), torch.bool), ACTION_KEY: ((b, t, m), torch.int64),
              ("next", *REWARD_KEY): ((b, t, m, 1), torch.float32),
              "done": ((b, t, 1), torch.bool), "n_aircraft": ((b, t, 1), torch.int64)}
    for key in (DONE_KEY, TERMINATED_KEY, TRUNCATED_KEY):
        expect[("next", *key)] = ((b, t, m, 1), torch.bool)
    for key in ADJ_KEYS:
        expect[key] = ((b, t, m, m), torch.bool)
    for key, (shape, dtype) in expect.items():
        assert td[key].shape == shape, key
        assert td[key].dtype == dtype, key
    assert td[GROUP].batch_size == (b, t, m)
    assert (td["n_aircraft"].squeeze(-1) == td[MASK_KEY].sum(-1)).all()


def test_default_max_slots_never_makes_a_pair_wait():
    """2·max_concurrent fixed slots spawn exactly like a core that grows whenever needed."""
    cfg = _cfg()
    assert default_max_slots(cfg) == 20
    env = AirspaceGraphEnv(cfg, n_airspaces=4, seed=5)
    grown = BatchedAirspace(SimConfig(initial_slots=2, grow_slots=True), 4)
    env.reset()
    grown.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(300):
        # Lowest-free slot choice makes both layouts coincide while <= 20 slots are needed, so
        # per-slot actions mean the same aircraft in both.
        act = rng.integers(0, 7, (4, 20))
        env.sim.step(act)
        grown.step(np.pad(act, ((0, 0), (0, grown.n_slots - 20))) if grown.n_slots > 20
                   else act[:, :grown.n_slots])
        assert (env.sim.n_spawned == grown.n_spawned).all()
        assert grown.n_slots <= 32 and not grown.present[:, 20:].any()


# ---------------------------------------------------------------------- per-slot semantics
def test_empty_slots_and_newcomers():
    env = AirspaceGraphEnv(_cfg(max_concurrent=4, max_total=12), n_airspaces=4, seed=2)
    td = _run(env, 120)
    mask = td[MASK_KEY]
    empty = ~mask
    assert empty.any() and mask.any()
    assert (td[("next", *REWARD_KEY)].squeeze(-1)[empty] == 0).all()
    assert not td[("next", *DONE_KEY)].squeeze(-1)[empty].any()
    assert td[ACTION_MASK_KEY][empty].all()
    assert (td[OBS_KEY][empty] == 0).all()
    assert not td[ADJ_KEYS[0]][empty].any()
    # Newcomers: empty at the step's start, present next, nothing charged to their row.
    newcomer = empty & td[("next", *MASK_KEY)]
    assert newcomer.any()
    assert (td[("next", *REWARD_KEY)].squeeze(-1)[newcomer] == 0).all()
    # Every row with an end belongs to an aircraft present at the step's start.
    assert not (td[("next", *DONE_KEY)].squeeze(-1) & ~mask).any()


def test_leaver_slot_is_not_reused_in_the_same_step(monkeypatch):
    env = AirspaceGraphEnv(_cfg(), n_airspaces=4, seed=3)
    resets = []
    real_reset = env._reset
    monkeypatch.setattr(env, "_reset", lambda td, **kw: resets.append(td) or real_reset(td, **kw))
    td = _run(env, 400)
    term = td[("next", *TERMINATED_KEY)].squeeze(-1)
    assert term.sum() >= 4  # exits or crashes happened
    # Per-slot ends never trigger TorchRL's auto-reset (the root "done" prevails): only the
    # initial reset ran, no airspace finished its episode here.
    assert not td[("next", "done")].any() and len(resets) == 1
    # A terminated aircraft's slot is empty in the next state: no newcomer sneaks into its row.
    assert not td[("next", *MASK_KEY)][term].any()
    # ... and slots are reused later (a newcomer does take a once-freed slot).
    b, t, k = (int(i) for i in term.nonzero()[0])
    assert td[MASK_KEY][b, t + 1:, k].any() or td[("next", *MASK_KEY)][b, t + 1:, k].any()


def test_truncation_is_not_termination():
    env = AirspaceGraphEnv(_cfg(step_limit=5), n_airspaces=2, seed=4)
    td = env.rollout(5, break_when_any_done=False)
    nxt = td["next"]
    assert nxt["truncated"][:, -1].all() and not nxt["terminated"].any()
    assert not nxt["done"][:, :-1].any()
    last_mask = td[MASK_KEY][:, -1]
    # Truncated aircraft stay visible in the next state (their value bootstraps).
    assert (nxt[TRUNCATED_KEY][:, -1].squeeze(-1) == last_mask).all()
    assert (nxt[MASK_KEY][:, -1] == last_mask).all()
    assert not nxt[TERMINATED_KEY].any()
    assert (nxt[DONE_KEY] == nxt[TRUNCATED_KEY]).all()


def test_crash_terminates_with_crash_penalty():
    head_on = [dict(x_m=0.0, y_m=y, z_m=8000.0, heading_deg=h, speed_mps=250.0,
                    desired_alt_m=8000.0, desired_speed_mps=250.0, desired_heading_deg=h, pair=0)
               for y, h in ((-50_000.0, 0.0), (50_000.0, 180.0))]
    cfg = SimConfig(traffic=TrafficConfig(mode="scenario", scenario=head_on))
    env = AirspaceGraphEnv(cfg, n_airspaces=1, seed=0)
    assert env.n_slots == 2
    td = env.reset()
    for _ in range(40):
        td.set(ACTION_KEY, torch.zeros(1, 2, dtype=torch.int64))
        td = env.step(td)
        if td["next", "done"].any():
            break
        td = step_mdp(td)
    nxt = td["next"]
    assert nxt[TERMINATED_KEY].all() and not nxt[TRUNCATED_KEY].any()
    assert (nxt[REWARD_KEY] <= -99).all()
    assert nxt["terminated"].all() and not nxt["truncated"].any()
    assert not nxt[MASK_KEY].any() and nxt["crash_events"].item() == 1


# ---------------------------------------------------------------------- resets and seeding
def test_partial_reset_leaves_other_airspaces_untouched():
    env = AirspaceGraphEnv(n_airspaces=3, seed=6)
    td = _run(env, 10)[:, -1]
    td = step_mdp(td)
    before = td.clone()
    steps_before = env.sim.step_count.copy()
    td.set("_reset", torch.tensor([[False], [True], [False]]))
    out = env.reset(td)
    assert "_reset" not in out.keys()
    assert list(env.sim.step_count) == [steps_before[0], 0, steps_before[2]]
    for b in (0, 2):
        assert (out[b] == before[b]).all()
    assert not (out[OBS_KEY][1] == before[OBS_KEY][1]).all()
    # The reset airspace continues its own seeded stream: the same as a fresh env's second
    # episode of airspace 1.
    ref = AirspaceGraphEnv(n_airspaces=3, seed=6)
    ref.reset()
    ref.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, [3]))
    assert (ref.sim.x_m[1] == env.sim.x_m[1]).all()


def test_batched_equals_single_airspaces():
    seeds = [11, 12, 13, 14]
    batched = _run(AirspaceGraphEnv(n_airspaces=4, seed=seeds), 60, seed=9)
    gen = torch.Generator().manual_seed(9)
    acts = torch.stack([_actions(gen, 4, 20) for _ in range(60)], dim=1)  # [B, T, M]
    for b, s in enumerate(seeds):
        env = AirspaceGraphEnv(n_airspaces=1, seed=s)
        td = env.reset()
        for t in range(60):
            td.set(ACTION_KEY, acts[b:b + 1, t])
            td, td_next = env.step_and_maybe_reset(td)
            assert (td[0] == batched[b, t]).all(), (b, t)
            td = td_next


def test_same_seed_same_rollout_and_seed_matters():
    cfg, obs = SimConfig(), ObsSpec(n_intruders=1)
    a = _run(AirspaceGraphEnv(cfg, n_airspaces=2, seed=21, obs=obs), 40)
    b = _run(AirspaceGraphEnv(cfg, n_airspaces=2, seed=21, obs=obs), 40)
    c = _run(AirspaceGraphEnv(cfg, n_airspaces=2, seed=22, obs=obs), 40)
    assert (a == b).all()
    assert not (a[OBS_KEY] == c[OBS_KEY]).all()
    env = AirspaceGraphEnv(cfg, n_airspaces=2, obs=obs)
    env.set_seed(21)
    assert (_run(env, 40) == a).all()


# ---------------------------------------------------------------------- collector and GAE
def test_collector_auto_resets_keep_terminal_next_state():
    # One pair per episode in a small sector: airspaces finish at different steps (exits,
    # crashes or the step limit), so resets are partial.
    cfg = SimConfig(airspace=AirspaceConfig(radius_m=40_000.0),
                    traffic=TrafficConfig(max_total=2, step_limit=60))
    env = AirspaceGraphEnv(cfg, n_airspaces=4, seed=7)
    collector = Collector(env, policy=None, frames_per_batch=4 * 100, total_frames=4 * 400)
    n_ends, staggered = 0, False
    for data in collector:
        done = data["next", "done"].squeeze(-1)          # [B, T]
        n_ends += int(done.sum())
        staggered |= bool((done.sum(0) < 4).logical_and(done.sum(0) > 0).any())
        bs, ts = done[:, :-1].nonzero(as_tuple=True)
        for b, t in zip(bs.tolist(), ts.tolist(), strict=True):
            nxt = data["next"][b, t]
            root_after = data[b, t + 1]
            if nxt["terminated"].item():
                # Terminal state: everybody gone; the following root row is a fresh episode.
                assert nxt["n_aircraft"].item() == 0 and not nxt[MASK_KEY].any()
            else:
                assert nxt[TRUNCATED_KEY].squeeze(-1).equal(nxt[MASK_KEY])
            assert root_after["n_aircraft"].item() == 2 and not root_after["done"].item()
            assert not root_after[OBS_KEY].equal(nxt[OBS_KEY])
    collector.shutdown()
    assert n_ends >= 12 and staggered


def test_gae_consumes_the_layout():
    cfg = SimConfig(airspace=AirspaceConfig(radius_m=40_000.0),
                    traffic=TrafficConfig(max_concurrent=4, max_total=8, step_limit=90))
    env = AirspaceGraphEnv(cfg, n_airspaces=2, seed=8)
    data = _run(env, 150)
    value_key = (GROUP, "state_value")
    gen = torch.Generator().manual_seed(0)
    for prefix in ((), ("next",)):
        mask = data[(*prefix, *MASK_KEY)]
        data.set((*prefix, *value_key),
                 torch.rand(*mask.shape, 1, generator=gen) * mask.unsqueeze(-1))
    gamma = 0.9
    gae = GAE(gamma=gamma, lmbda=0.95, value_network=None)
    gae.set_keys(reward=REWARD_KEY, done=DONE_KEY, terminated=TERMINATED_KEY, value=value_key,
                 valid=MASK_KEY, advantage=(GROUP, "advantage"),
                 value_target=(GROUP, "value_target"))
    gae(data)
    adv = data[GROUP, "advantage"].squeeze(-1)
    valid = data[MASK_KEY]
    assert torch.isfinite(adv).all() and (adv[~valid] == 0).all()
    r = data[("next", *REWARD_KEY)].squeeze(-1)
    v = data[value_key].squeeze(-1)
    v_next = data[("next", *value_key)].squeeze(-1)
    term = data[("next", *TERMINATED_KEY)].squeeze(-1)
    trunc = data[("next", *TRUNCATED_KEY)].squeeze(-1)
    assert term.any() and trunc.any()
    # A trajectory's last step: no bootstrap after exit/crash, bootstrap after truncation.
    assert torch.allclose(adv[term], (r - v)[term], atol=1e-5)
    assert torch.allclose(adv[trunc], (r + gamma * v_next - v)[trunc], atol=1e-5)
