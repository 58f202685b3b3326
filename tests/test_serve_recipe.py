"""The live recipe (preset cpu-small-live): cpu-small with a 0.25 s lookahead, and it trains."""

from __future__ import annotations

from dataclasses import replace

import pytest

from moglow.cli import main
from moglow.synthesis import Synthesizer
from moglow.training.presets import PRESETS


def test_the_live_recipe_is_cpu_small_with_a_quarter_second_of_lookahead():
    live, small = PRESETS["cpu-small-live"], PRESETS["cpu-small"]
    assert live.moglow.lookahead == 5 and small.moglow.lookahead == 20
    assert replace(live, moglow=replace(live.moglow, lookahead=20), preset="cpu-small") == small


def test_a_preset_on_a_base_changes_only_what_it_says_and_refuses_cycles(tmp_path, monkeypatch):
    from moglow.errors import ConfigError
    from moglow.training import presets

    monkeypatch.setattr(presets, "FOLDER", tmp_path)
    (tmp_path / "a.toml").write_text("hidden = 64\nlr = 1e-3\n[style.speed]\ndynamics_style_scale = true\n")
    (tmp_path / "b.toml").write_text('base = "a"\nlr = 2e-3\n[style.speed]\nspeech_dynamics = true\n')
    a, b = presets.load_preset(tmp_path / "a.toml"), presets.load_preset(tmp_path / "b.toml")
    assert (b.moglow.hidden, b.lr, a.lr) == (64, 2e-3, 1e-3)
    assert b.style_overrides == {"speed": {"dynamics_style_scale": True, "speech_dynamics": True}}
    (tmp_path / "a.toml").write_text('base = "b"\n')
    with pytest.raises(ConfigError, match="without cycles"):
        presets.load_preset(tmp_path / "b.toml")


@pytest.mark.slow
def test_the_live_recipe_trains_and_answers_within_a_third_of_a_second(data_dir, tmp_path):
    from moglow.data.prepare import prepare_corpus

    corpus = prepare_corpus(data_dir / "zeggs-9j", tmp_path / "corpus", progress=False)
    tiny = "max_steps=4 hidden=16 num_steps=2 batch_size=4 val_every=2 checkpoint_every=2 val_windows=2"
    tiny += " motion_samples=1 dev_samples=0 window_frames=40 threads=1 progress_bar=false"
    sets = [arg for pair in tiny.split() for arg in ("--set", pair)]
    assert main(["train", str(corpus), "--out", str(tmp_path / "run"), "--preset", "cpu-small-live", *sets]) == 0
    synthesizer = Synthesizer(tmp_path / "run" / "best.pt")
    assert synthesizer.model.config.lookahead == 5
    assert synthesizer.stream().latency_seconds == pytest.approx(0.25 + 1024 / 16000)
