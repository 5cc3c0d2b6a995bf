"""Spec builder for the graph layout of :mod:`marl_atc.rl.keys`, shared by both environments."""

from __future__ import annotations

import torch
from torchrl.data import Categorical, Composite, Unbounded

from .keys import GROUP


def _bool(shape, device) -> Categorical:
    return Categorical(2, shape=torch.Size(shape), dtype=torch.bool, device=device)


def graph_specs(batch_shape: tuple[int, ...], n_slots: int, obs_dim: int, n_actions: int,
                device, root_counters: tuple[str, ...] = ()) -> dict[str, Composite]:
    """Specs for ``batch_shape`` airspaces × ``n_slots`` slots.

    Returns a dict with ``observation``, ``action``, ``reward`` and ``done`` Composites, to be
    assigned to ``env.observation_spec``, ``full_action_spec``, ``full_reward_spec`` and
    ``full_done_spec``.  ``root_counters`` names extra root int64 ``[*batch, 1]`` observations.
    """
    b = tuple(batch_shape)
    bm = (*b, n_slots)
    obs = Composite(
        {GROUP: Composite(
            observation=Unbounded(shape=(*bm, obs_dim), dtype=torch.float32, device=device),
            mask=_bool(bm, device),
            action_mask=_bool((*bm, n_actions), device),
            adj_all=_bool((*bm, n_slots), device),
            adj_c1=_bool((*bm, n_slots), device),
            adj_c2=_bool((*bm, n_slots), device),
            shape=bm, device=device)},
        **{name: Unbounded(shape=(*b, 1), dtype=torch.int64, device=device)
           for name in root_counters},
        shape=b, device=device)
    action = Composite(
        {GROUP: Composite(action=Categorical(n_actions, shape=bm, dtype=torch.int64,
                                             device=device), shape=bm, device=device)},
        shape=b, device=device)
    reward = Composite(
        {GROUP: Composite(reward=Unbounded(shape=(*bm, 1), dtype=torch.float32, device=device),
                          shape=bm, device=device)},
        shape=b, device=device)
    slot_done = {k: _bool((*bm, 1), device) for k in ("done", "terminated", "truncated")}
    done = Composite(
        {GROUP: Composite(slot_done, shape=bm, device=device),
         **{k: _bool((*b, 1), device) for k in ("done", "terminated", "truncated")}},
        shape=b, device=device)
    return {"observation": obs, "action": action, "reward": reward, "done": done}
