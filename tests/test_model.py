"""MoGlow: config, control layout, data dropout, teacher forcing vs the step-by-step path."""

import pytest
import torch

from moglow.errors import ConfigError
from moglow.model.config import MoGlowConfig
from moglow.model.control import assemble, window_blocks

B, W, DM, DA, S, TAU, R = 2, 30, 4, 3, 2, 5, 4
N = W - TAU - R


def _windows(seed=0, style_dim=S):
    g = torch.Generator().manual_seed(seed)
    motion = torch.randn(B, W, DM, generator=g)
    speech = torch.randn(B, W, DA, generator=g)
    style = torch.randn(B, W, style_dim, generator=g)
    return motion, speech, style


def test_config_round_trip_and_control_dim():
    cfg = MoGlowConfig(motion_dim=DM, speech_dim=DA, style_dim=S, tau=TAU, lookahead=R)
    assert MoGlowConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.control_dim == TAU * DM + (TAU + R + 1) * DA + S


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="hiden"):
        MoGlowConfig.from_dict({"motion_dim": 4, "speech_dim": 3, "hiden": 8})
    with pytest.raises(ConfigError, match="data_dropout"):
        MoGlowConfig(motion_dim=4, speech_dim=3, data_dropout=1.5)
    with pytest.raises(ConfigError, match="conditioner"):
        MoGlowConfig(motion_dim=4, speech_dim=3, conditioner="transformer")


def test_window_control_layout():
    motion, speech, style = _windows()
    cond = assemble(*window_blocks(motion, speech, style, TAU, R))
    assert cond.shape == (B, N, TAU * DM + (TAU + R + 1) * DA + S)
    for i in (0, 7, N - 1):
        t = TAU + i
        expected = torch.cat(
            [motion[:, t - TAU : t].flatten(1), speech[:, t - TAU : t + R + 1].flatten(1), style[:, t]], dim=1
        )
        torch.testing.assert_close(cond[:, i], expected, rtol=0, atol=0)


def test_single_frame_control_matches_window_control():
    motion, speech, style = _windows()
    cond = assemble(*window_blocks(motion, speech, style, TAU, R))
    t = TAU + 3
    one = assemble(motion[:, None, t - TAU : t], speech[:, None, t - TAU : t + R + 1], style[:, None, t])
    torch.testing.assert_close(one[:, 0], cond[:, 3], rtol=0, atol=0)


def test_speech_only_control_has_no_style_block():
    motion, speech, style = _windows(style_dim=0)
    cond = assemble(*window_blocks(motion, speech, style, TAU, R))
    assert cond.shape[-1] == TAU * DM + (TAU + R + 1) * DA


def test_data_dropout_p0_p1_and_whole_frames():
    motion, speech, style = _windows()
    blocks = window_blocks(motion, speech, style, TAU, R)
    clean = assemble(*blocks)
    torch.testing.assert_close(assemble(*blocks, dropout=0.0), clean)
    dropped = assemble(*blocks, dropout=1.0)
    assert torch.all(dropped[..., : TAU * DM] == 0)
    torch.testing.assert_close(dropped[..., TAU * DM :], clean[..., TAU * DM :])

    half = assemble(*blocks, dropout=0.5, generator=torch.Generator().manual_seed(3))
    frames = half[..., : TAU * DM].reshape(B, N, TAU, DM)
    zero = (frames == 0).all(-1)
    kept = (frames == clean[..., : TAU * DM].reshape(B, N, TAU, DM)).all(-1)
    assert torch.all(zero | kept), "dropout must zero whole pose frames"
    assert 0.3 < zero.float().mean() < 0.7
    again = assemble(*blocks, dropout=0.5, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(again, half, rtol=0, atol=0)


def test_short_windows_are_rejected():
    motion, speech, style = _windows()
    with pytest.raises(ValueError, match="too short"):
        window_blocks(motion[:, :9], speech[:, :9], style[:, :9], TAU, R)
