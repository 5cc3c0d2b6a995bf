"""The core's named state rows (``marl_atc.sim.layout.rows``) and ``reward.compute`` against a
plain per-aircraft loop."""

import numpy as np
import pytest

from marl_atc.sim import layout, records
from marl_atc.task.config import RewardConfig
from marl_atc.task.reward import RewardConstants, compute


def test_named_rows_name_the_rows_they_slice():
    f = layout.FLOAT_SLOTS
    assert f[layout.DYN] == layout.DYN_SLOTS
    assert f[layout.XY] == ("x_m", "y_m") and f[layout.XYZ] == ("x_m", "y_m", "z_m")
    assert f[layout.Z_HDG] == ("z_m", "heading_deg")
    assert f[layout.CMD] == layout.CMD_SLOTS
    assert f[layout.CMD_Z_HDG] == ("alt_cmd_m", "heading_cmd_deg")
    assert f[layout.DESIRED] == tuple(want for want, _ in layout.GOAL_SLOTS)
    assert f[layout.ACTUAL] == tuple(have for _, have in layout.GOAL_SLOTS)
    stack = f[layout.ACTUAL]
    assert (stack[layout.D_ALT], stack[layout.D_HDG], stack[layout.D_SPD]) == (
        "z_m", "heading_deg", "speed_mps")
    assert layout.BOOL_SLOTS[records.B_REC] == ("ever_in_c2", "ever_in_partner_c2")
    # [z, heading] take [alt_cmd, heading_cmd] row for row
    assert [n.split("_")[0] for n in f[layout.CMD_Z_HDG]] == ["alt", "heading"]


def test_rows_reject_a_reordered_layout():
    index = {name: k for k, name in enumerate(("a", "b", "c", "d"))}
    assert layout.rows(index, "b", "c") == slice(1, 3)
    with pytest.raises(AssertionError, match="contiguous"):
        layout.rows(index, "a", "c")             # a gap
    with pytest.raises(AssertionError, match="contiguous"):
        layout.rows(index, "c", "b")             # out of order
    with pytest.raises(AssertionError, match="within the first 2"):
        layout.rows(index, "b", "c", limit=2)    # outside the dynamic rows


@pytest.mark.parametrize("shaping", [True, False])
def test_reward_compute_against_loop(shaping):
    rng = np.random.default_rng(0)
    rew = RewardConfig(crash_penalty=-500.0, shaping=shaping)
    shape = (3, 8)
    goal, in_c2, ctrl, present, crashed = (rng.random(shape) < p for p in
                                           (0.5, 0.3, 0.7, 0.9, 0.1))
    phi0, phi1 = rng.uniform(-2, 0, shape), rng.uniform(-2, 0, shape)
    safety = rng.uniform(-5, 0, shape)
    full = compute(goal, in_c2, ctrl, phi0, phi1, rew, crashed=crashed, safety=safety,
                   was_present=present)
    # the 0-d constants give the same numbers, bit for bit
    np.testing.assert_array_equal(
        full, compute(goal, in_c2, ctrl, phi0, phi1, RewardConstants(rew), crashed=crashed,
                      safety=safety, was_present=present))
    plain = compute(goal, None, ctrl, phi0, phi1, rew)
    for idx in np.ndindex(shape):
        shaped = (0.99 * phi1[idx] - phi0[idx]) if shaping else 0.0
        r_plain = (1.0 if goal[idx] else 0.0) + shaped if ctrl[idx] else 0.0
        assert plain[idx] == pytest.approx(r_plain, abs=1e-12)
        r = ((-1.0 if in_c2[idx] else 1.0 if goal[idx] else 0.0) + shaped) if ctrl[idx] else 0.0
        r += safety[idx] if present[idx] else 0.0
        if crashed[idx]:
            r = -500.0 - (phi0[idx] if shaping else 0.0)
        assert full[idx] == pytest.approx(r, abs=1e-12)


@pytest.mark.parametrize("part", ["pairs", "crashes", "records", "constants", "state"])
def test_core_parts_take_named_state_and_do_not_import_the_core(part):
    """The step's parts read the airspace's public arrays and the state passed to them
    (``PairState``, ``StepConstants``): no private attribute of another object, and no import
    of :mod:`marl_atc.sim.core` (not even for type checking), so core -> parts is one way."""
    import ast
    from pathlib import Path

    import marl_atc.sim as sim_pkg

    path = Path(sim_pkg.__file__).parent / f"{part}.py"
    tree = ast.parse(path.read_text())
    private = [f"{node.value.id}.{node.attr}" for node in ast.walk(tree)
               if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
               and node.value.id == "sim" and node.attr.startswith("_")]
    assert private == []
    imported = [node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)]
    assert "core" not in imported and "marl_atc.sim.core" not in imported
