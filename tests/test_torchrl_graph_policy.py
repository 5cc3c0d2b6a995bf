"""The project's graph actor-critic on TorchRL's grouped TensorDict of the fixed-agent view
(:mod:`marl_atc.rl.graph_policy`) and ``train/torchrl_mappo.py --policy gat``.

The reference for the module's outputs is the project's own net called on the simulator's own
inputs (``obs.compute(sim)``, ``sim.present``, ``sim.adjacency()``), not anything rebuilt from
the slot observation.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import marl_atc
from marl_atc.models import MODEL_LAYERS, GraphNet, ModelConfig, build_net
from marl_atc.rl.graph_policy import SlotGraphNet, slot_actor, slot_critic, slot_graph

ROOT = Path(__file__).resolve().parents[1]

#: Two converging pairs at once (one inside C1, one inside C2: both adjacencies have edges from
#: the first step), a lone aircraft and a late one: 8 slots hold empty ones throughout.
SCENARIO = """\
- {x_m: -20000, y_m: 0, z_m: 8000, heading_deg: 90, speed_mps: 230,
   desired_alt_m: 8000, desired_speed_mps: 230, desired_heading_deg: 90}
- {x_m: -5000, y_m: 3000, z_m: 8200, heading_deg: 270, speed_mps: 230,
   desired_alt_m: 8200, desired_speed_mps: 230, desired_heading_deg: 270}
- {x_m: 40000, y_m: 40000, z_m: 8000, heading_deg: 0, speed_mps: 230,
   desired_alt_m: 8000, desired_speed_mps: 230, desired_heading_deg: 0}
- {x_m: 45000, y_m: 42000, z_m: 8300, heading_deg: 180, speed_mps: 230,
   desired_alt_m: 8300, desired_speed_mps: 230, desired_heading_deg: 180}
- {x_m: -90000, y_m: -50000, z_m: 7000, heading_deg: 45, speed_mps: 230,
   desired_alt_m: 7000, desired_speed_mps: 230, desired_heading_deg: 45}
- {t_s: 20, x_m: 0, y_m: -100000, z_m: 7000, heading_deg: 0, speed_mps: 230,
   desired_alt_m: 7000, desired_speed_mps: 230, desired_heading_deg: 0}
"""
N_SLOTS = 8


@pytest.fixture(autouse=True)
def _one_thread(one_torch_thread):
    """Tiny nets: one torch thread (the shared fixture of conftest.py)."""


@pytest.fixture
def scenario(tmp_path) -> str:
    path = tmp_path / "encounters.yaml"
    path.write_text(SCENARIO)
    return str(path)


def _env(scenario: str, **kw):
    return marl_atc.parallel_env(fixed_agents=True, scenario=scenario, n_slots=N_SLOTS,
                                 obs={"n_intruders": 2}, step_limit=60, **kw)


def _episode(env, seed: int = 0, steps: int = 40):
    """``steps`` states of one episode flown with random allowed actions: per state the slot
    observations ``[N, F + 1]`` and the simulator's own net inputs (observation ``[N, F]``,
    present ``[N]``, adjacencies ``[N, N]``), both before the step's action."""
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    states = []
    for _ in range(steps):
        sim = env.sim
        states.append((np.stack([obs[s] for s in env.possible_agents]),
                       (env.obs.compute(sim)[0], sim.present[0].copy(),
                        *(a[0] for a in sim.adjacency()))))
        actions = {s: int(rng.choice(np.flatnonzero(infos[s]["action_mask"])))
                   for s in env.agents}
        obs, _, _, _, infos = env.step(actions)
        if not env.agents:
            break
    return states


@pytest.mark.parametrize("layer", MODEL_LAYERS)
def test_logits_equal_the_project_net_on_the_simulators_inputs(scenario, layer):
    """Per-slot logits of the module on the grouped slot observations ``[T, N, F + 1]`` equal the
    project's net (``build_net``, the same weights) on the simulator's observation, presence
    and adjacency, state by state; the rebuilt graph is the simulator's exactly."""
    env = _env(scenario)
    air = env.config.airspace
    torch.manual_seed(0)
    model = ModelConfig(layer=layer)
    module = SlotGraphNet.build(env.obs.dim + 1, 7, model, air)
    reference = build_net(env.obs.dim, 7, model, air)
    reference.load_state_dict(module.net.state_dict())
    assert type(module.net) is type(reference)
    if layer == "gat":
        assert isinstance(module.net, GraphNet)
    states = _episode(env)
    slot_obs = torch.from_numpy(np.stack([s for s, _ in states]))         # [T, N, F + 1]
    graph = slot_graph(slot_obs, air)
    with torch.no_grad():
        got = module(slot_obs)                                            # [T, N, 7]
        want = torch.stack([reference(*(torch.from_numpy(np.asarray(a)) for a in ref))
                            for _, ref in states])
    edges = [0, 0]
    for t, (_, (_, present, *adjs)) in enumerate(states):
        assert np.array_equal(graph.mask[t].numpy(), present)
        for mine, theirs in zip(graph[2:], adjs, strict=True):
            assert np.array_equal(mine[t].numpy(), theirs), t
        edges[0] += int(adjs[1].sum())
        edges[1] += int(adjs[2].sum())
    assert min(edges) > 0, edges                                          # C1 and C2 edges seen
    assert (~graph.mask).any(dim=-1).all()                                # empty slots each step
    torch.testing.assert_close(got, want)
    assert torch.equal(got[~graph.mask], torch.zeros_like(got[~graph.mask]))


def test_vertical_distance_of_exactly_the_half_height_is_outside():
    """Altitudes on the 100 m grid put pairs exactly H_C1 (1200 m) or H_C2 (600 m) apart; the
    core's strict ``<`` leaves them outside, and so must the rebuilt graph, although float32
    features bring 6200 m and 7400 m (6800 m) back ~0.1 mm closer than they are."""
    env = marl_atc.parallel_env(fixed_agents=True, n_slots=5)
    air = env.config.airspace
    obs = torch.zeros(5, env.obs.dim + 1)
    obs[:4, -1] = 1.0
    alt_mid = 0.5 * (air.alt_min_m + air.alt_max_m)
    alt_half = 0.5 * (air.alt_max_m - air.alt_min_m)
    placed = [(0.0, 6200.0), (5000.0, 7400.0), (2000.0, 6800.0), (6000.0, 7399.0)]
    for k, (x, z) in enumerate(placed):
        obs[k, 0] = x / air.radius_m
        obs[k, 2] = (z - alt_mid) / alt_half
    z_back = obs[:4, 2].double() * alt_half + alt_mid
    assert z_back[1] - z_back[0] < 1200.0 and z_back[2] - z_back[0] < 600.0   # the rounding
    g = slot_graph(obs, air)
    assert not g.adj_c1[0, 1] and not g.adj_c1[1, 0]          # exactly 1200 m apart
    assert g.adj_c1[0, 2] and not g.adj_c2[0, 2]              # 600 m: in C1, not in C2
    assert g.adj_c1[0, 3] and g.adj_c1[3, 0]                  # 1199 m
    assert g.adj_all[:4, :4].sum() == 12 and not g.adj_all[4].any()


def test_rebuilt_graph_is_the_simulators_over_a_training_episode():
    """Training traffic (aircraft on the altitude grid, pairs often exactly H_C1 apart): the
    graph rebuilt from the slot observations equals ``sim.adjacency()`` at every step."""
    env = marl_atc.parallel_env(fixed_agents=True, traffic="training", step_limit=60,
                                obs={"n_intruders": 4})
    air = env.config.airspace
    states = _episode(env, seed=1, steps=60)
    graph = slot_graph(torch.from_numpy(np.stack([s for s, _ in states])), air)
    alt_mid = 0.5 * (air.alt_min_m + air.alt_max_m)
    alt_half = 0.5 * (air.alt_max_m - air.alt_min_m)
    ties = 0
    for t, (slot_obs, (_, present, *adjs)) in enumerate(states):
        for mine, theirs in zip(graph[2:], adjs, strict=True):
            assert np.array_equal(mine[t].numpy(), theirs), t
        # present pairs exactly H_C1 apart (altitudes back to the metre: they are on the grid)
        alt = np.round(slot_obs[present, 2].astype(np.float64) * alt_half + alt_mid)
        ties += int((np.abs(alt[:, None] - alt[None, :]) == air.c1_half_height_m).sum())
    assert ties > 0


def _wrapped(scenario: str):
    from torchrl.envs import PettingZooWrapper

    pz = _env(scenario)
    return PettingZooWrapper(env=pz, seed=0), pz.config.airspace


def test_masked_actions_get_zero_probability(scenario):
    """Inside TorchRL's ``ProbabilisticActor`` (``MaskedCategorical``) on the wrapper's grouped
    TensorDict: a masked action has probability exactly 0 and is never sampled; an empty slot
    takes no-op with log-probability 0; the critic gives one value per slot."""
    env, air = _wrapped(scenario)
    obs_dim = env.observation_spec["slot", "observation"].shape[-1]
    torch.manual_seed(0)
    actor = slot_actor(SlotGraphNet.build(obs_dim, 7, airspace=air))
    critic = slot_critic(SlotGraphNet.build(obs_dim, 1, airspace=air))
    td = env.reset()
    # A stricter mask than the env's (it allows all 7 to a controllable aircraft): a random
    # subset per slot, at least one action each; empty slots keep their only-no-op mask.
    g = torch.Generator().manual_seed(1)
    mask = torch.rand(N_SLOTS, 7, generator=g) < 0.4
    mask[torch.arange(N_SLOTS), torch.randint(7, (N_SLOTS,), generator=g)] = True
    active = td["slot", "observation"][:, -1] > 0
    td["slot", "action_mask"] = torch.where(active[:, None], mask, td["slot", "action_mask"])
    with torch.no_grad():
        probs = actor.get_dist(td).probs
        draws = torch.stack([actor(td.clone())["slot", "action"] for _ in range(200)])
    allowed = td["slot", "action_mask"]
    assert torch.equal(probs[~allowed], torch.zeros_like(probs[~allowed]))
    torch.testing.assert_close(probs.sum(-1), torch.ones(N_SLOTS))
    assert allowed.gather(-1, draws.T).all()
    # a short rollout through the env: [T, N] actions and log-probs, [T, N, 1] values
    with torch.no_grad():
        rollout = critic(env.rollout(5, actor))
    assert rollout["slot", "action"].shape == (5, N_SLOTS)
    assert rollout["slot", "state_value"].shape == (5, N_SLOTS, 1)
    empty = rollout["slot", "observation"][..., -1] == 0
    assert empty.any() and (rollout["slot", "action"][empty] == 0).all()
    assert (rollout["slot", "action_log_prob"][empty] == 0).all()


@pytest.mark.parametrize("out_dim", [7, 1])
def test_absent_slots_do_not_change_present_outputs(scenario, out_dim):
    """An empty slot (``active`` 0) holding another aircraft's features - on top of it, so it
    would be in its C1 and C2 if present - changes no present slot's output, and neither does
    dropping the empty slots altogether; marking it present does change them."""
    env = _env(scenario)
    torch.manual_seed(0)
    net = SlotGraphNet.build(env.obs.dim + 1, out_dim, airspace=env.config.airspace)
    slot_obs = torch.from_numpy(_episode(env, steps=5)[-1][0])              # [N, F + 1]
    present = slot_obs[:, -1] > 0
    empty = int(torch.nonzero(~present)[0, 0])
    ghost = slot_obs.clone()
    ghost[empty, :-1] = slot_obs[0, :-1]                                    # slot 0's twin
    with torch.no_grad():
        base, with_ghost = net(slot_obs), net(ghost)
        alone = net(slot_obs[present])
        ghost[empty, -1] = 1.0
        with_twin = net(ghost)
    torch.testing.assert_close(with_ghost, base, rtol=0, atol=0)
    assert not with_ghost[empty].any()
    torch.testing.assert_close(alone, base[present])
    assert not torch.allclose(with_twin[present], base[present])


def _script():
    path = ROOT / "train" / "torchrl_mappo.py"
    spec = importlib.util.spec_from_file_location("torchrl_mappo", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_policy_flag_names_the_project_layers():
    """``--policy`` offers the MLP and every ``marl_atc.models`` layer; the graph critic has no
    IPPO variant, so ``--critic local`` with a graph policy is an argparse error."""
    script = _script()
    assert script.POLICIES == ("mlp", *MODEL_LAYERS)
    assert script.parse_args(["--policy", "gat"]).policy == "gat"
    with pytest.raises(SystemExit) as err:
        script.parse_args(["--policy", "gat", "--critic", "local"])
    assert err.value.code == 2


def test_torchrl_mappo_trains_the_gat_and_writes_a_project_checkpoint(tmp_path, scenario):
    """``train/torchrl_mappo.py --policy gat --out DIR`` as a user runs it: a few iterations of
    TorchRL's MAPPO on the project's GAT; ``metrics.json`` holds the printed rows, and the
    checkpoint's actor, rebuilt by the project's ``load_actor``, flies the evaluation episode to
    the return the run printed last (the trained weights, not a fresh net)."""
    from marl_atc.baselines.checkpoint import load_actor
    from marl_atc.env.train_scripts import greedy_return

    out = tmp_path / "run"
    args = ["--policy", "gat", "--scenario", scenario, "--n-slots", str(N_SLOTS),
            "--step-limit", "30", "--iterations", "3", "--frames-per-batch", "120",
            "--minibatch-size", "60", "--num-epochs", "2", "--seed", "0", "--out", str(out)]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.run([sys.executable, str(ROOT / "train" / "torchrl_mappo.py"), *args],
                          capture_output=True, text=True, timeout=300, env=env, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    printed = [line for line in proc.stdout.splitlines() if re.match(r"iteration \d+: ", line)]
    assert len(printed) == 4
    metrics = json.loads((out / "metrics.json").read_text())
    rows = metrics["rows"]
    assert metrics["args"]["policy"] == "gat" and len(rows) == 4
    for row in rows[1:]:
        for key in ("loss_objective", "loss_critic", "loss_entropy"):
            assert math.isfinite(row[key]), row
    assert rows[-1]["frames"] == 360
    actor, config = load_actor(out / "checkpoint.pt")
    assert isinstance(actor, GraphNet) and config["model"]["layer"] == "gat"
    pz = marl_atc.parallel_env(fixed_agents=True, scenario=scenario, n_slots=N_SLOTS,
                               obs=config["obs"], step_limit=30)
    net = SlotGraphNet(actor, pz.config.airspace)

    def act(obs, mask):
        with torch.no_grad():
            logits = net(torch.as_tensor(obs))
        return logits.masked_fill(~torch.as_tensor(mask), -torch.inf).argmax(-1).numpy()

    assert greedy_return(pz, act, metrics["args"]["eval_seed"]) == rows[-1]["eval_return"]
