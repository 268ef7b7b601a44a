"""One config-file format for the PINN and the Nash-DQN (preset name or TOML overrides)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

pytest.importorskip("torch")

import nashq
import pinn
import swarmocp as so


@pytest.mark.parametrize("load", [pinn.load_config, nashq.load_config])
def test_both_loaders_share_the_format_and_errors(load, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("steps = = 3\n")
    with pytest.raises(ValueError, match=r"bad.toml: malformed TOML"):
        load(bad)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text('preset = "huge"\n')
    pattern = r"`preset` must be one of \['paper', 'quick'\]; got 'huge'"
    with pytest.raises(ValueError, match=pattern):
        load(wrong)
    with pytest.raises(ValueError, match="cannot read config file"):
        load(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="must be a preset"):
        load("fast")


def test_overrides_apply_on_top_of_the_base_preset(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('preset = "quick"\nseed = 7\n')
    assert pinn.load_config(f).seed == 7
    assert pinn.load_config(f).width == pinn.preset("quick").width
    assert nashq.load_config(f).seed == 7
    assert nashq.load_config(f).episodes == nashq.PRESETS["quick"].episodes


@pytest.mark.parametrize("case", ["four-region", "ten-region"])
def test_the_example_hybrid_configs_load_for_their_case(case):
    path = Path(__file__).resolve().parents[1] / "examples" / f"pinn-{case}-hybrid.toml"
    game = so.get_case(case)
    listed = tomllib.loads(path.read_text())
    cfg = pinn.load_config(path, game).to_dict()
    base = pinn.preset(listed.pop("preset"), game).to_dict()
    assert {k: cfg[k] for k in listed} == listed
    assert {k for k in cfg if cfg[k] != base[k]} == {k for k in listed if listed[k] != base[k]}
