"""Presets as files, style overrides and the nested baseline config: held to what 0625140's
presets gave (tests/fixtures/presets-0625140.json) and to run folders it wrote."""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from moglow.errors import ConfigError
from moglow.model.baselines import BaselineConfig
from moglow.model.config import MoGlowConfig
from moglow.training.config import BASELINE_KEYS, MODEL_FIELDS, TrainConfig
from moglow.training.overrides import apply_overrides
from moglow.training.presets import FOLDER, PRESETS, load_preset, preset_config

FIXTURES = Path(__file__).parent / "fixtures"
BEFORE = json.loads((FIXTURES / "presets-0625140.json").read_text())
OLD_LISTS = ("interaction_styles", "scale_styles", "no_speech_dynamics_styles")
# recipe changes since 0625140 (docs/speech.md, docs/training.md), model and training fields alike
CHANGED = {"cpu-small": {"flow_speech": "timing", "motion_check_seconds": 60.0, "calibrate_temperature": True}}


def _flat(config: TrainConfig, key: str):
    """The value of a flat (0625140) key in `config`, as JSON has it (tuples as lists)."""
    if key in MODEL_FIELDS:
        return getattr(config.moglow, key)
    if key in BASELINE_KEYS:
        return getattr(config.baseline, BASELINE_KEYS[key])
    value = getattr(config, key)
    return list(value) if isinstance(value, tuple) else value


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_each_preset_file_gives_todays_settings(name):
    config, before = preset_config(name), BEFORE[name]["train"]
    changed = CHANGED.get(name, {})
    flat = {**{k: v for k, v in before.items() if k not in OLD_LISTS and k != "moglow"}, **before["moglow"], **changed}
    assert {k: _flat(config, k) for k in flat} == flat
    old = TrainConfig.from_dict(before)  # the old lists read as the file's style tables
    model = {k: v for k, v in changed.items() if k in MODEL_FIELDS}
    train = {k: v for k, v in changed.items() if k not in MODEL_FIELDS}
    assert config == replace(old, moglow=replace(old.moglow, **model), **train)
    assert replace(config, model="cvae").baseline_config(45, 27).to_dict() == BEFORE[name]["baseline"]


@pytest.mark.parametrize("name", sorted(BEFORE))
def test_each_run_style_gets_todays_model(name):
    config = preset_config(name)
    base = config.moglow.choices()
    for style, changes in BEFORE[name]["style_changes"].items():
        channels = tuple(c for c in style.split(",") if c)
        model = replace(config, style=channels).model_config(45, 27, len(channels))
        assert {k: v for k, v in model.choices().items() if base[k] != v} == changes, style
        assert (model.motion_dim, model.speech_dim, model.style_dim) == (45, 27, len(channels))


def test_every_preset_is_a_file_named_as_it():
    assert sorted(PRESETS) == sorted(p.stem for p in FOLDER.glob("*.toml")) == sorted({*BEFORE, "cpu-small-live"})
    assert all(config.preset == name for name, config in PRESETS.items())
    assert PRESETS["cpu-small"].style_overrides == {
        "symmetry": {"dynamics_style_interaction": True},
        "speed": {"dynamics_style_scale": True},
        "radius": {"speech_dynamics": False},
    }


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("hiden = 3\n", r"mine\.toml.*unknown train config field\(s\) hiden"),
        (
            "[style.loudness]\nspeech_dynamics = false\n",
            r"\[style\.loudness\]: unknown style channel; use one of height",
        ),
        ("[style.speed]\nbatch_size = 3\n", r"\[style\.speed\]: unknown model field\(s\) batch_size"),
        ('hidden = "256"\n', r"mine\.toml: hidden = '256': expected a whole number"),
        ("[style.speed]\nspeech_dynamics = 1\n", r"\[style\.speed\]: speech_dynamics = 1: expected true or false"),
        ('preset = "other"\n', r"`preset` cannot be set in a preset \(the preset's name is its file name"),
        ("hidden = \n", r"mine\.toml: unreadable"),
    ],
)
def test_a_wrong_preset_file_names_the_file_and_the_key(tmp_path, text, message):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_preset(path)


def test_a_preset_file_reads_floats_and_lists(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('lr = 1\nlr_floor = 1\niqr_styles = ["height"]\n[style.height]\nhidden = 32\n')
    config = load_preset(path)
    assert config.preset == "mine" and config.lr == 1.0 and isinstance(config.lr, float)
    assert config.iqr_styles == ("height",)
    assert replace(config, style=("height",)).model_config(4, 5, 1).hidden == 32


@pytest.mark.parametrize("run", ["run-dyn", "run-plain"])
def test_an_old_run_config_reads_to_its_saved_model(run):
    saved = json.loads((FIXTURES / "runs-0625140" / run / "config.json").read_text())
    assert any(key in saved["train"] for key in OLD_LISTS) and "baseline_hidden" in saved["train"]
    config = TrainConfig.from_dict(saved["train"])
    model = MoGlowConfig.from_dict(saved["model"])
    assert config.model_config(model.motion_dim, model.speech_dim, model.style_dim, model.given_dim) == model
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert config.baseline.hidden == saved["train"]["baseline_hidden"]


def test_the_baseline_config_is_nested_and_read_from_flat_keys():
    flat = TrainConfig.from_dict({"model": "lstm", "baseline_hidden": 64, "smoothing": "none", "tau": 3})
    nested = TrainConfig.from_dict({"model": "lstm", "baseline": {"hidden": 64, "smoothing": "none"}, "tau": 3})
    assert (
        flat == nested == apply_overrides(TrainConfig(model="lstm"), ["baseline_hidden=64", "smoothing=none", "tau=3"])
    )
    saved = flat.to_dict()
    assert saved["baseline"]["hidden"] == 64 and not set(saved) & set(BASELINE_KEYS)  # written once, nested
    built = flat.baseline_config(45, 27)
    assert (built.kind, built.hidden, built.tau, built.lookahead, built.smoothing) == ("lstm", 64, 3, 20, "none")
    assert BaselineConfig.from_dict(built.to_dict()) == built  # the checkpoint's form, every field
    with pytest.raises(ConfigError, match="baseline: kind are set by the run"):
        TrainConfig.from_dict({"baseline": {"kind": "arp"}})


def test_saved_style_overrides_are_checked():
    with pytest.raises(ConfigError, match="run.json: style_overrides must map style channels"):
        TrainConfig.from_dict({"style_overrides": ["radius"]}, source="run.json")
    with pytest.raises(ConfigError, match="style override of 'radius': unknown model field"):
        TrainConfig.from_dict({"style_overrides": {"radius": {"batch_size": 3}}})
