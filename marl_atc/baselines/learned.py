"""Trained actors as policies on the batched core.

:class:`LearnedPolicy` wraps one actor ``GraphNet`` and the
:class:`~marl_atc.sim.obs_spec.ObsSpec` it was trained on: observations from ``obs.compute(sim)``,
adjacency from ``sim.adjacency()``, logits under ``torch.inference_mode()``, masked by
``sim.action_mask()``; greedy (argmax) by default, or sampled (``sample=True``) with Gumbel noise
from a ``torch.Generator`` per run (seeded from the run's evaluation seed and a per-policy tag,
so a run's draws do not depend on the other runs in its batch).

:class:`GroupedPolicy` flies several actors in one batch of airspaces — the evaluation protocol
puts the 5 checkpoints × 5 seeds of a (method, density) cell into one ``BatchedAirspace`` of 25
airspaces, rows ``[c·S, (c+1)·S)`` belonging to checkpoint c.  Observations and adjacency are
computed once per step (per distinct ``ObsSpec``) for the whole batch; each net then runs on its
own rows.

A spec with surveillance noise (``ObsSpec.noisy``) observes through a generator that the
evaluation passes (``LearnedPolicy(..., obs_rng=...)``, ``policy_inputs(..., rng=...)``: one
``np.random.Generator`` per airspace, or one for all), so the same generator seeds give the same
observations; without one, ``reset`` gives each run its own from the run's seed
(``SeedSequence([seed, POLICY_STREAM, 3])``, the same for every policy flying that seed).  A
noiseless spec never constructs or draws from one.  Members of a :class:`GroupedPolicy` with
equal specs share one observation, drawn from the first's generator(s).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from marl_atc.sim.compact import PresentSlots, present_slots
from marl_atc.sim.core import BatchedAirspace
from marl_atc.sim.obs_spec import ObsSpec
from marl_atc.sim.observation import RngArg

from .base import POLICY_STREAM, RngLike, obs_noise_rngs

__all__ = ["GroupedPolicy", "LearnedPolicy", "policy_inputs"]


def policy_inputs(sim: BatchedAirspace, obs: ObsSpec, device: str | torch.device = "cpu",
                  rng: RngArg | None = None) -> dict[str, torch.Tensor]:
    """Network inputs of every airspace under the observation settings ``obs``, compacted to
    the present aircraft.

    The core's slot count only grows (it doubles when traffic needs it), so most slots are
    empty most of the day; the nets are permutation-equivariant and padding-invariant
    (``tests/test_models.py``), so they run on the present aircraft moved to the front, padded to
    the batch's largest count ``P``: ``obs [B, P, F]``, ``mask [B, P]``, ``adj_all``,
    ``adj_c1``, ``adj_c2`` ``[B, P, P]``, ``action_mask [B, P, 7]`` and ``slots [B, P]`` (the
    core slot of each entry, for scattering actions back).  ``rng``: the observation noise's
    generator(s) of a noisy ``obs`` (:meth:`ObsSpec.compute`)."""
    layout = present_slots(sim.present)
    a_all, a_c1, a_c2 = (layout.gather_pairs(a) for a in sim.adjacency())
    as_t = lambda a: torch.from_numpy(np.ascontiguousarray(a)).to(device)  # noqa: E731
    return {"obs": as_t(layout.gather(obs.compute(sim, rng=rng))), "mask": as_t(layout.valid),
            "adj_all": as_t(a_all), "adj_c1": as_t(a_c1), "adj_c2": as_t(a_c2),
            "action_mask": as_t(layout.gather(sim.action_mask())), "slots": as_t(layout.slots)}


def _generator(seed: int, tag: int) -> torch.Generator:
    state = np.random.SeedSequence([int(seed), POLICY_STREAM, 2, int(tag)]).generate_state(2)
    g = torch.Generator()
    g.manual_seed(int(state[0]) << 32 | int(state[1]))
    return g


class LearnedPolicy:
    """One trained actor (module docstring).

    Args:
        actor_net: ``GraphNet``-like module, ``forward(obs, mask, adj_all, adj_c1, adj_c2)``
            → ``[..., M, 7]`` logits.
        obs: the observation settings the net was trained on (its input width is
            ``obs.dim``); policies with equal specs share one observation computation.
        sample: sample from the masked softmax instead of taking the argmax.
        name: label in result tables.
        tag: mixed into the per-run sampling seeds (distinct per checkpoint of a cell).
        obs_rng: the observation noise's generator(s) when ``obs`` is noisy (one
            ``np.random.Generator`` per airspace of the simulator it flies, or one for all);
            the evaluation's own, never the simulator's.  None: :meth:`reset` derives one per
            run from its seed.
    """

    def __init__(self, actor_net: torch.nn.Module, obs: ObsSpec, sample: bool = False,
                 name: str = "learned", device: str | torch.device = "cpu", tag: int = 0,
                 obs_rng: RngArg | None = None):
        if not isinstance(obs, ObsSpec):
            raise TypeError(f"obs must be an ObsSpec (the net's observation settings), got "
                            f"{type(obs).__name__}")
        self.net = actor_net.to(device).eval()
        self.obs = obs
        self.sample = bool(sample)
        self.name = name
        self.device = device
        self.tag = tag
        self.obs_rng = obs_rng
        self._own_obs_rng = obs_rng is None
        self._gens: list[torch.Generator] | None = None

    def reset(self, sim: BatchedAirspace, seeds: Sequence[int]) -> None:
        self._gens = [_generator(s, self.tag) for s in seeds]
        if self._own_obs_rng and self.obs.noisy:
            self.obs_rng = obs_noise_rngs(seeds)

    def act_inputs(self, inputs: dict[str, torch.Tensor], rows: np.ndarray,
                   gens: Sequence[torch.Generator] | None, n_slots: int) -> np.ndarray:
        """Actions ``[len(rows), n_slots]`` for the airspaces ``rows`` of precomputed
        :func:`policy_inputs`."""
        idx = torch.as_tensor(rows, dtype=torch.long, device=inputs["obs"].device)
        sel = {k: v.index_select(0, idx) for k, v in inputs.items()}
        with torch.inference_mode():
            logits = self.net(sel["obs"], sel["mask"], sel["adj_all"], sel["adj_c1"],
                              sel["adj_c2"])
        return self.choose(sel, logits, rows, gens, n_slots)

    def choose(self, sel: dict[str, torch.Tensor], logits: torch.Tensor, rows: np.ndarray,
               gens: Sequence[torch.Generator] | None, n_slots: int) -> np.ndarray:
        """Masked greedy (or Gumbel-sampled) actions ``[len(rows), n_slots]`` from
        ``logits [len(rows), P, 7]`` of the inputs ``sel`` selected for airspaces ``rows``."""
        with torch.inference_mode():
            logits = logits.float().masked_fill(~sel["action_mask"], float("-inf"))
            if self.sample:
                if gens is None or len(gens) != len(rows):
                    gens = [_generator(int(r), self.tag) for r in rows]
                noise = torch.stack([torch.rand(logits.shape[1:], generator=g, dtype=torch.float64)
                                     for g in gens]).to(logits.device)
                gumbel = -torch.log(-torch.log(noise.clamp_min(1e-300)))
                logits = logits + gumbel.to(logits.dtype)
            actions = logits.argmax(dim=-1)
        out = np.zeros((len(rows), n_slots), np.int64)
        # ``out``'s rows are the selected airspaces themselves, not their rows in the batch;
        # padding entries are not written, so absent slots stay 0.
        layout = PresentSlots(np.arange(len(rows)), sel["slots"].cpu().numpy(),
                              sel["mask"].cpu().numpy())
        layout.scatter_into(out, actions.cpu().numpy())
        return out

    def inputs(self, sim: BatchedAirspace) -> dict[str, torch.Tensor]:
        """:func:`policy_inputs` with this net's observation settings."""
        return policy_inputs(sim, self.obs, self.device, self.obs_rng)

    def act(self, sim: BatchedAirspace, rng: RngLike = None) -> np.ndarray:
        return self.act_inputs(self.inputs(sim), np.arange(sim.n_airspaces), self._gens,
                               sim.n_slots)


class GroupedPolicy:
    """Several policies sharing one batch: ``groups[k]`` = the airspace rows of ``policies[k]``.

    Learned members share the observation/adjacency computation; any other member (a baseline)
    is asked for the whole batch and its rows are kept.
    """

    def __init__(self, policies: Sequence, groups: Sequence[Sequence[int]], name: str = "grouped"):
        if len(policies) != len(groups):
            raise ValueError("one row group per policy is needed")
        self.policies = list(policies)
        self.groups = [np.asarray(g, dtype=np.int64) for g in groups]
        self.name = name
        self._gens: list[list[torch.Generator] | None] = [None] * len(self.policies)
        self._stacks = _stack_learned(self.policies, self.groups)

    def reset(self, sim: BatchedAirspace, seeds: Sequence[int]) -> None:
        seeds = list(seeds)
        for k, (p, rows) in enumerate(zip(self.policies, self.groups, strict=True)):
            if isinstance(p, LearnedPolicy):
                self._gens[k] = [_generator(seeds[r], p.tag) for r in rows]
                if p._own_obs_rng and p.obs.noisy:      # it observes the whole batch
                    p.obs_rng = obs_noise_rngs(seeds)
            else:
                p.reset(sim, seeds)

    def act(self, sim: BatchedAirspace, rng: RngLike = None) -> np.ndarray:
        out = np.zeros((sim.n_airspaces, sim.n_slots), np.int64)
        cache: dict[ObsSpec, dict[str, torch.Tensor]] = {}
        stacked = {k for stack in self._stacks for k in stack.members}
        for stack in self._stacks:
            first = self.policies[stack.members[0]]
            # An ObsSpec is hashable and everything the observation depends on.
            if first.obs not in cache:
                cache[first.obs] = first.inputs(sim)
            for k, sel, logits in stack.logits(cache[first.obs], self.groups):
                out[self.groups[k]] = self.policies[k].choose(sel, logits, self.groups[k],
                                                              self._gens[k], sim.n_slots)
        for k, (p, rows) in enumerate(zip(self.policies, self.groups, strict=True)):
            if k in stacked:
                continue
            if isinstance(p, LearnedPolicy):
                if p.obs not in cache:
                    cache[p.obs] = p.inputs(sim)
                out[rows] = p.act_inputs(cache[p.obs], rows, self._gens[k], sim.n_slots)
            else:
                out[rows] = p.act(sim, rng)[rows]
        return out


class _StackedNets:
    """Learned members with one architecture, evaluated as one batched forward over their
    stacked weights (:class:`~marl_atc.models.stacked.StackedGraphNet`) instead of one forward
    each: a cell's 5 checkpoints cost about one forward per step."""

    def __init__(self, members: list[int], nets: list[torch.nn.Module]):
        from marl_atc.models.stacked import StackedGraphNet

        self.members = members
        self.forward = StackedGraphNet(nets)

    def logits(self, inputs: dict[str, torch.Tensor], groups: list[np.ndarray]):
        """Yield ``(member, selected inputs, logits [R, P, 7])`` for every member."""
        rows = np.concatenate([groups[k] for k in self.members])
        idx = torch.as_tensor(rows, dtype=torch.long, device=inputs["obs"].device)
        sel = {k: v.index_select(0, idx) for k, v in inputs.items()}
        g = len(self.members)
        with torch.inference_mode():
            logits = self.forward(*(sel[key].unflatten(0, (g, -1)) for key in _NET_INPUTS))
        for j, k in enumerate(self.members):
            yield k, {key: v.unflatten(0, (g, -1))[j] for key, v in sel.items()}, logits[j]


_NET_INPUTS = ("obs", "mask", "adj_all", "adj_c1", "adj_c2")


def _stack_learned(policies: list, groups: list[np.ndarray]) -> list[_StackedNets]:
    """Group learned members that can share one stacked forward: same architecture and
    observation settings, and the same number of airspace rows."""
    from marl_atc.models.stacked import stackable

    buckets: dict[tuple, list[int]] = {}
    for k, p in enumerate(policies):
        if isinstance(p, LearnedPolicy):
            shapes = tuple((n, tuple(v.shape)) for n, v in p.net.state_dict().items())
            key = (type(p.net), shapes, p.obs, len(groups[k]), str(p.device))
            buckets.setdefault(key, []).append(k)
    return [_StackedNets(ks, [policies[k].net for k in ks]) for ks in buckets.values()
            if stackable([policies[k].net for k in ks])]
