"""eval/screen.py: one line per controller on short days; bad controllers fail with exit 2."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("screen_cli", ROOT / "eval" / "screen.py")
screen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(screen)


def test_screen_prints_one_line_per_controller(capsys):
    assert screen.main(["--hours", "0.05", "--seeds", "1000", "nominal",
                        'planner{"horizon_s": 30}']) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert len(lines) == 2
    assert "nominal" in lines[0] and "conflicts_solved_pct" in lines[0]
    assert "planner" in lines[1] and "candidates" in lines[1]


@pytest.mark.parametrize("spec,message", [('planner{"horizon": 60}', "horizon"),
                                          ("planner{nope", "JSON"),
                                          ("no_such_rule", "unknown policy")])
def test_screen_rejects_bad_controllers(capsys, spec, message):
    assert screen.main(["--hours", "0.05", spec]) == 2
    assert message in capsys.readouterr().err


def test_screen_rejects_bad_numbers():
    with pytest.raises(SystemExit) as err:
        screen.main(["--density", "-1", "nominal"])
    assert err.value.code == 2
    with pytest.raises(SystemExit):
        screen.main(["--seeds", "a,b", "nominal"])
