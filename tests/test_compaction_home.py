"""The present-first layout's homes (``sim/compact.py`` for numpy, ``models/compact.py`` for
torch) and their users, each against a plain Python loop over airspaces and slots."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from marl_atc.models.compact import SlotRows, compacted, present_first
from marl_atc.sim.compact import present_first_slots, present_groups, present_slots


def loop_slots(present_row, n: int) -> list[int]:
    """Slow reference: the present slots in slot order, then the empty ones, cut to ``n``."""
    m = len(present_row)
    order = [j for j in range(m) if present_row[j]] + [j for j in range(m) if not present_row[j]]
    return order[:n]


def default_n(present: np.ndarray) -> int:
    return max([1] + [int(sum(row)) for row in present])


def masks(seed: int = 0):
    """Presence masks of assorted shapes: empty and full rows, a batch without aircraft, one
    slot, freed slots between present ones."""
    rng = np.random.default_rng(seed)
    out = [np.zeros((3, 5), bool), np.ones((2, 4), bool), np.array([[True], [False]])]
    for _ in range(20):
        b, m = rng.integers(1, 9), rng.integers(1, 30)
        present = rng.random((b, m)) < rng.random()
        present[0] = False
        out.append(present)
    return out


@pytest.mark.parametrize("present", masks())
def test_numpy_and_torch_slot_orders_equal_the_loop(present):
    n = default_n(present)
    want = np.array([loop_slots(row, n) for row in present])
    got = present_first_slots(present)
    assert got.shape == (present.shape[0], n) and np.array_equal(got, want)
    idx, n_t = present_first(torch.from_numpy(present))
    assert n_t == n and idx.dtype == torch.long and np.array_equal(idx.numpy(), want)
    k = present.shape[1]                                       # explicit n: every slot
    full = np.array([loop_slots(row, k) for row in present])
    assert np.array_equal(present_first_slots(present, k), full)
    assert np.array_equal(present_first(torch.from_numpy(present), k)[0].numpy(), full)


@pytest.mark.parametrize("present", masks(1)[3:])
def test_present_slots_gather_scatter_and_pairs_equal_the_loop(present):
    rng = np.random.default_rng(2)
    b, m = present.shape
    airspaces = np.flatnonzero(rng.random(b) < 0.7)
    layout = present_slots(present, airspaces)
    n = default_n(present[airspaces])
    values = rng.normal(size=(b, m, 2))
    pairs = rng.normal(size=(b, m, m, 3))
    assert layout.n == n and np.array_equal(layout.airspaces, airspaces)
    gathered, gathered_pairs = layout.gather(values), layout.gather_pairs(pairs)
    pair_valid = layout.pair_valid()
    for g, a in enumerate(airspaces):
        slots = loop_slots(present[a], n)
        for i, si in enumerate(slots):
            assert layout.slots[g, i] == si and layout.valid[g, i] == present[a, si]
            assert np.array_equal(gathered[g, i], values[a, si])
            for j, sj in enumerate(slots):
                assert np.array_equal(gathered_pairs[g, i, j], pairs[a, si, sj])
                assert pair_valid[g, i, j] == (present[a, si] and present[a, sj] and i != j)
    out = np.full((b, m, 2), -1.0)
    layout.scatter_into(out, gathered * 2)
    for a in range(b):
        for s in range(m):
            want = values[a, s] * 2 if a in airspaces and present[a, s] else -1.0
            assert np.array_equal(out[a, s], np.broadcast_to(want, (2,)))


def test_present_groups_cover_each_occupied_airspace_once_in_loop_order():
    present = masks(3)[5]
    present = np.concatenate([present, np.random.default_rng(4).random((40, present.shape[1]))
                              < 0.1])
    seen = []
    for group in present_groups(present):
        n = default_n(present[group.airspaces])
        assert group.n == n
        assert np.array_equal(group.slots, [loop_slots(present[a], n) for a in group.airspaces])
        seen += group.airspaces.tolist()
    assert sorted(seen) == [a for a in range(len(present)) if present[a].any()]


@pytest.mark.parametrize("use_samples", [False, True])
def test_slot_rows_gather_equals_the_loop(use_samples):
    g = torch.Generator().manual_seed(5)
    mask = torch.rand(7, 9, generator=g) < 0.4
    samples = torch.tensor([1, 4, 5]) if use_samples else None
    sub = mask if samples is None else mask[samples]
    idx, n = present_first(sub)
    layout = SlotRows.of(idx, 9, samples)
    values = torch.randn(7, 9, 2, generator=g)
    pairs = torch.randn(7, 9, 9, 3, generator=g)
    flat_pairs = torch.rand(7, 9, 9, generator=g) < 0.5
    gathered, gp, gf = layout.gather(values), layout.gather_pairs(pairs), layout.gather_pairs(
        flat_pairs)
    assert gathered.shape == (len(sub), n, 2) and gp.shape == (len(sub), n, n, 3)
    for r, s in enumerate(range(7) if samples is None else samples.tolist()):
        slots = loop_slots(mask[s].tolist(), n)
        for i, si in enumerate(slots):
            assert layout.rows[r * n + i] == s * 9 + si
            assert torch.equal(gathered[r, i], values[s, si])
            for j, sj in enumerate(slots):
                assert torch.equal(gp[r, i, j], pairs[s, si, sj])
                assert gf[r, i, j] == flat_pairs[s, si, sj]


def test_compacted_equals_the_loop_bit_for_bit():
    """A per-slot forward whose value is exact in float (integers): ``compacted`` over groups of
    samples equals the same function evaluated airspace by airspace, slot by slot."""
    g = torch.Generator().manual_seed(6)
    s, m = 300, 24
    counts = torch.randint(0, m + 1, (s,), generator=g)
    mask = torch.rand(s, m, generator=g).argsort(-1) < counts.unsqueeze(-1)
    obs = torch.randint(-5, 5, (s, m, 2), generator=g).float()
    adj = (torch.rand(s, m, m, generator=g) < 0.3) & mask[:, :, None] & mask[:, None, :]

    def forward(o, msk, adjs):
        return (2 * o + adjs[0].float().sum(-1, keepdim=True)) * msk.unsqueeze(-1)

    out = compacted(forward, obs, mask, (adj,), 2)
    want = torch.zeros(s, m, 2)
    for b in range(s):
        for i in range(m):
            if mask[b, i]:
                want[b, i] = 2 * obs[b, i] + sum(float(adj[b, i, j]) for j in range(m))
    assert torch.equal(out, want)


def test_imitation_compact_equals_the_loop():
    from marl_atc.training.imitation import _compact

    rng = np.random.default_rng(7)
    present = rng.random((5, 11)) < 0.35
    obs = torch.from_numpy(rng.normal(size=(5, 11, 3)).astype(np.float32))
    adj = torch.from_numpy(rng.random((5, 11, 11)) < 0.5)
    labels = torch.from_numpy(rng.integers(0, 7, (5, 11)))
    rec = TensorDict({"observation": obs, "adj_c1": adj, "expert_action": labels},
                     batch_size=[5, 11])
    out = _compact(rec, present)
    n = default_n(present)
    assert out.shape == (5, n)
    for b in range(5):
        slots = loop_slots(present[b], n)
        for i, si in enumerate(slots):
            assert torch.equal(out["observation"][b, i], obs[b, si])
            assert out["expert_action"][b, i] == labels[b, si]
            for j, sj in enumerate(slots):
                assert out["adj_c1"][b, i, j] == adj[b, si, sj]


def test_policy_inputs_and_action_scatter_equal_the_loop():
    from marl_atc.baselines import LearnedPolicy, policy_inputs
    from marl_atc.sim import BatchedAirspace, SimConfig
    from marl_atc.sim.obs_spec import ObsSpec

    sim = BatchedAirspace(SimConfig(initial_slots=24), n_airspaces=3)
    sim.reset(seed=3)
    for _ in range(30):
        sim.step(np.zeros((3, sim.n_slots), np.int64))
    spec = ObsSpec(n_intruders=2)
    inputs = policy_inputs(sim, spec)
    features, adjs, action_mask = spec.compute(sim), sim.adjacency(), sim.action_mask()
    n = default_n(sim.present)
    assert inputs["obs"].shape[:2] == (3, n) and sim.present.sum() > 3
    for b in range(3):
        slots = loop_slots(sim.present[b], n)
        for i, si in enumerate(slots):
            assert inputs["slots"][b, i] == si and inputs["mask"][b, i] == sim.present[b, si]
            assert np.array_equal(inputs["obs"][b, i].numpy(), features[b, si])
            assert np.array_equal(inputs["action_mask"][b, i].numpy(), action_mask[b, si])
            for key, a in zip(("adj_all", "adj_c1", "adj_c2"), adjs, strict=True):
                assert [bool(inputs[key][b, i, j]) for j in range(n)] == \
                    [bool(a[b, si, sj]) for sj in slots]
    # Logits that pick action (slot mod 7) where it is allowed, else the first allowed one:
    # the scatter puts each present aircraft's action into its own slot and 0 elsewhere.
    logits = torch.nn.functional.one_hot(inputs["slots"] % 7, 7).float()
    acts = LearnedPolicy(torch.nn.Identity(), spec).choose(inputs, logits, np.arange(3), None,
                                                           sim.n_slots)
    for b in range(3):
        for s in range(sim.n_slots):
            allowed = np.flatnonzero(action_mask[b, s])
            want = (s % 7 if s % 7 in allowed else allowed[0]) if sim.present[b, s] else 0
            assert acts[b, s] == want, (b, s)
