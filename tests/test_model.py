"""MoGlow: config, control layout, data dropout, teacher forcing vs the step-by-step path."""

import pytest
import torch

from moglow.errors import ConfigError
from moglow.model.config import MoGlowConfig
from moglow.model.control import centre_windows, timing_windows, window_blocks
from moglow.model.dynamics import LinearDynamics, fit_least_squares
from moglow.model.moglow import MoGlow

B, W, DM, DA, S, TAU, R = 2, 30, 4, 3, 2, 5, 4
N = W - TAU - R


@pytest.fixture(autouse=True)
def one_thread():
    """Tiny tensors: one thread is faster, and immune to other processes on the cores."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _windows(seed=0, style_dim=S, given_dim=0):
    g = torch.Generator().manual_seed(seed)
    motion = torch.randn(B, W, given_dim + DM, generator=g)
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


def _plain(style_dim=S, **choices):
    """A MoGlow with unit normalisation (raw inputs are the standardised ones)."""
    cfg = MoGlowConfig(motion_dim=DM, speech_dim=DA, style_dim=style_dim, tau=TAU, lookahead=R, num_steps=2, hidden=8)
    return MoGlow(cfg if not choices else MoGlowConfig(**{**cfg.to_dict(), **choices}), generator=0)


def _conditioning(model, motion, speech, style, dropout=False, generator=None):
    """c_t (B, N, C) of the windows' target frames."""
    return model.window_control(motion, speech, style, dropout, generator)[0].joined()


def _frame_control(model, past, window, style_t, given_window=None):
    """c_t (B, C) of one frame from its past poses, raw speech window and style."""
    window = window if given_window is None else torch.cat([window, given_window], -1)
    return model.control(past, model.external(window), style_t).joined()


def test_window_control_layout():
    motion, speech, style = _windows()
    cond = _conditioning(_plain(), motion, speech, style)
    assert cond.shape == (B, N, TAU * DM + (TAU + R + 1) * DA + S)
    for i in (0, 7, N - 1):
        t = TAU + i
        expected = torch.cat(
            [motion[:, t - TAU : t].flatten(1), speech[:, t - TAU : t + R + 1].flatten(1), style[:, t]], dim=1
        )
        torch.testing.assert_close(cond[:, i], expected, rtol=0, atol=0)


def test_single_frame_control_matches_window_control():
    motion, speech, style = _windows()
    model = _plain()
    cond = _conditioning(model, motion, speech, style)
    t = TAU + 3
    one = _frame_control(model, motion[:, t - TAU : t], speech[:, t - TAU : t + R + 1], style[:, t])
    torch.testing.assert_close(one, cond[:, 3], rtol=0, atol=0)


def test_speech_only_control_has_no_style_block():
    motion, speech, style = _windows(style_dim=0)
    cond = _conditioning(_plain(style_dim=0), motion, speech, style)
    assert cond.shape[-1] == TAU * DM + (TAU + R + 1) * DA


def test_data_dropout_p0_p1_and_whole_frames():
    motion, speech, style = _windows()
    clean = _conditioning(_plain(), motion, speech, style)
    torch.testing.assert_close(_conditioning(_plain(data_dropout=0.0), motion, speech, style, True), clean)
    dropped = _conditioning(_plain(data_dropout=1.0), motion, speech, style, True)
    assert torch.all(dropped[..., : TAU * DM] == 0)
    torch.testing.assert_close(dropped[..., TAU * DM :], clean[..., TAU * DM :])

    half = _conditioning(_plain(data_dropout=0.5), motion, speech, style, True, torch.Generator().manual_seed(3))
    frames = half[..., : TAU * DM].reshape(B, N, TAU, DM)
    zero = (frames == 0).all(-1)
    kept = (frames == clean[..., : TAU * DM].reshape(B, N, TAU, DM)).all(-1)
    assert torch.all(zero | kept), "dropout must zero whole pose frames"
    assert 0.3 < zero.float().mean() < 0.7
    again = _conditioning(_plain(data_dropout=0.5), motion, speech, style, True, torch.Generator().manual_seed(3))
    torch.testing.assert_close(again, half, rtol=0, atol=0)


def test_short_windows_are_rejected():
    motion, speech, style = _windows()
    with pytest.raises(ValueError, match="too short"):
        window_blocks(motion[:, :9], speech[:, :9], style[:, :9], TAU, R)


# --- the network -------------------------------------------------------------------------------


def _model(style_dim=S, conditioner="lstm", prior="gaussian", seed=0, given_dim=0, linear_dynamics=False, **choices):
    """A small MoGlow sampling DM channels (after `given_dim` given ones)."""
    cfg = MoGlowConfig(
        motion_dim=given_dim + DM,
        speech_dim=DA,
        style_dim=style_dim,
        given_dim=given_dim,
        tau=TAU,
        lookahead=R,
        num_steps=3,
        hidden=8,
        conditioner_layers=2,
        conditioner=conditioner,
        prior=prior,
        linear_dynamics=linear_dynamics,
        **choices,
    )
    model = MoGlow(cfg, generator=seed)
    motion, speech, style = _windows(seed=1, style_dim=style_dim, given_dim=given_dim)
    model.set_normalisation(
        speech.mean((0, 1)), speech.std((0, 1)) + 0.5, style.mean((0, 1)), style.abs().mean((0, 1)) + 0.5
    )
    fit = [
        _windows(seed=10 + k, style_dim=style_dim, given_dim=given_dim) for k in range(6 if cfg.speech_dynamics else 0)
    ]
    fit = [motion, speech, style] if not fit else [torch.cat(parts) for parts in zip(*fit)]  # more rows than columns
    model.fit_dynamics(zip(fit[0], fit[1], fit[2] if style_dim else [None] * len(fit[0])))
    model.data_init(motion, speech, style)
    with torch.no_grad():  # move the zero-initialised coupling outputs off the identity
        for step in model.flow.steps:
            last = [m for m in step.coupling.conditioner.modules() if isinstance(m, torch.nn.Linear)][-1]
            for p in last.parameters():
                p.normal_(0, 0.3, generator=torch.Generator().manual_seed(7))
    return model.eval()


def test_normalisation_applies_to_speech_and_style():
    model = _model()
    motion, speech, style = _windows()
    cond = _conditioning(model, motion, speech, style)
    t = TAU
    sp = (speech[:, 0 : TAU + R + 1] - model.speech_mean) / model.speech_std
    torch.testing.assert_close(cond[:, 0, TAU * DM : TAU * DM + sp[0].numel()], sp.flatten(1))
    torch.testing.assert_close(cond[:, 0, -S:], (style[:, t] - model.style_mean) / model.style_std)


@pytest.mark.parametrize("conditioner", ["lstm", "gru", "mlp"])
def test_teacher_forcing_equals_stepwise_densities(conditioner):
    model = _model(conditioner=conditioner)
    motion, speech, style = _windows(seed=2)
    with torch.no_grad():
        ll = model.log_likelihood(motion, speech, style)
        assert ll.shape == (B, N) and torch.isfinite(ll).all()
        state = None
        stepwise = []
        for t in range(TAU, W - R):
            cond = _frame_control(model, motion[:, t - TAU : t], speech[:, t - TAU : t + R + 1], style[:, t])[:, None]
            z, logdet, state = model.flow(motion[:, t : t + 1], cond, state)
            stepwise.append(model.prior.log_prob(z) + logdet)
    torch.testing.assert_close(torch.cat(stepwise, 1), ll, rtol=0, atol=1e-4)


@pytest.mark.parametrize("given_dim,linear_dynamics", [(0, False), (3, False), (3, True), (3, "speech")])
def test_step_inverts_the_teacher_forced_path(given_dim, linear_dynamics):
    """step from a zero latent gives the pose whose latent is 0, with the same next state."""
    model = _model(
        given_dim=given_dim, linear_dynamics=bool(linear_dynamics), speech_dynamics=linear_dynamics == "speech"
    )
    motion, speech, style = _windows(seed=3, given_dim=given_dim)
    given, pose = model.split(motion)
    t = TAU + 4
    past, window, style_t = pose[:, t - TAU : t], speech[:, t - TAU : t + R + 1], style[:, t]
    window = torch.cat([window, given[:, t - TAU : t + R + 1]], -1) if given_dim else window
    frames = model.frame_flow("reference")
    with torch.no_grad():
        rows = model.prepare(window, frames)
        x_t, state = [], []
        for b in range(B):
            x, _, s = model.step(past[b : b + 1], rows.row(b), style_t[b : b + 1], torch.zeros(1, DM), None, frames)
            x_t.append(x)
            state.append(s)
        x_t = torch.cat(x_t)
        control = model.control(past, model.external(window), style_t)
        u = model.dynamics(x_t, control.dynamics)[0]
        z, _, state_fwd = model.flow(u[:, None], control.joined()[:, None], None)
    torch.testing.assert_close(z, torch.zeros_like(z), rtol=0, atol=1e-4)
    for b in range(B):
        for (h, c), (h2, c2) in zip(state[b], state_fwd):
            torch.testing.assert_close(h, h2[:, b : b + 1])
            torch.testing.assert_close(c, c2[:, b : b + 1])


def test_given_channels_are_controls_not_samples():
    """FB-C: the first channels enter the control next to the speech, r frames ahead, and
    only the others are modelled."""
    model = _model(given_dim=3)
    assert model.config.pose_dim == DM and model.config.control_dim == TAU * DM + (TAU + R + 1) * (DA + 3) + S
    motion, speech, style = _windows(seed=9, given_dim=3)
    with torch.no_grad():
        cond = _conditioning(model, motion, speech, style)
        t = TAU + 2
        external = torch.cat([(speech - model.speech_mean) / model.speech_std, motion[..., :3]], -1)
        expected = torch.cat(
            [
                motion[:, t - TAU : t, 3:].flatten(1),
                external[:, t - TAU : t + R + 1].flatten(1),
                (style[:, t] - model.style_mean) / model.style_std,
            ],
            1,
        )
        torch.testing.assert_close(cond[:, 2], expected)
        ll = model.log_likelihood(motion, speech, style)
        k = TAU + 12  # move the given channels of frame k only
        moved = motion.clone()
        moved[:, k, :3] += 1.0
        ll_moved = model.log_likelihood(moved, speech, style)
    first_seen = k - R - TAU  # the first target frame (index from TAU) whose window reaches k
    torch.testing.assert_close(ll_moved[:, :first_seen], ll[:, :first_seen], rtol=0, atol=0)
    assert (ll_moved[:, first_seen] - ll[:, first_seen]).abs().min() > 1e-4
    past, window = motion[:, :TAU, 3:], speech[:, : TAU + R + 1]
    with pytest.raises(ValueError, match="0 given"):
        _frame_control(_model(), past, window, style[:, 0], given_window=motion[:, : TAU + R + 1, :3])
    with pytest.raises(ValueError, match="3 given"):
        _frame_control(model, past, window, style[:, 0], given_window=motion[:, : TAU + R + 1, :2])
    with pytest.raises(ConfigError, match="given_dim"):
        MoGlowConfig(motion_dim=4, speech_dim=3, given_dim=3)


def test_data_dropout_in_log_likelihood():
    model = _model()
    motion, speech, style = _windows(seed=8)
    with torch.no_grad():
        clean = model.log_likelihood(motion, speech, style)
        g = torch.Generator().manual_seed(0)
        dropped = model.log_likelihood(motion, speech, style, dropout=True, generator=g)
        model.config.data_dropout = 0.0
        no_p = model.log_likelihood(motion, speech, style, dropout=True, generator=g)
    torch.testing.assert_close(no_p, clean, rtol=0, atol=0)
    assert not torch.allclose(dropped, clean)


def test_training_gradient_reaches_every_parameter():
    model = _model().train()
    motion, speech, style = _windows(seed=9)
    (-model.log_likelihood(motion, speech, style, dropout=True).mean()).backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing


def _rows(sequences, tau, interaction=False):
    """Per sequence of (poses (T, P), style (T, S) or None, drive (T, D) or None): (contexts
    (T - tau, R), next poses) in the layout of `moglow.model.dynamics` (past poses, style,
    style (x) moves, drive, drive (x) move), for `fit_least_squares`."""
    rows = []
    for x, style, drive in sequences:
        past = x.unfold(0, tau, 1)[:-1].transpose(-1, -2)  # (T - tau, tau, P), oldest first
        parts = [past.flatten(1)]
        if style is not None:
            parts.append(style[tau:])
            if interaction:
                moves = (past[:, :-1] - past[:, -1:]).flatten(1)
                parts.append((style[tau:, :, None] * moves[:, None]).flatten(1))
        if drive is not None:
            move = past[:, -1] - past[:, -2]
            parts += [drive[tau:], (drive[tau:, :, None] * move[:, None]).flatten(1)]
        rows.append((torch.cat(parts, 1), x[tau:]))
    return rows


def test_least_squares_recovers_a_linear_process():
    """A 2-channel process x_t = A1 x_{t-1} + A2 x_{t-2} + B s_t + b + noise is recovered."""
    rng = torch.Generator().manual_seed(0)
    a1, a2 = torch.tensor([[0.5, 0.2], [-0.1, 0.6]]), torch.tensor([[0.2, 0.0], [0.1, 0.1]])
    b_style, bias = torch.tensor([[0.3], [-0.2]]), torch.tensor([0.05, -0.1])
    sequences = []
    for _ in range(4):
        style = torch.randn(3000, 1, generator=rng)
        x = torch.zeros(3000, 2)
        for t in range(2, 3000):
            x[t] = a2 @ x[t - 2] + a1 @ x[t - 1] + b_style @ style[t] + bias + 0.1 * torch.randn(2, generator=rng)
        sequences.append((x, style, None))
    weight, fitted_bias = fit_least_squares(_rows(sequences, 2), 5, ridge=1e-6)
    torch.testing.assert_close(weight, torch.cat([a2, a1, b_style], dim=1), rtol=0, atol=0.02)
    torch.testing.assert_close(fitted_bias, bias, rtol=0, atol=0.01)
    with pytest.raises(ValueError, match="longer than tau"):
        fit_least_squares([], 5)


def test_least_squares_recovers_a_style_modulated_process():
    """x_t = A2 x_{t-2} + A1 x_{t-1} + B s_t + C s_t (x_{t-2} - x_{t-1}) + b + noise: with the
    interaction, C (how the style changes the continuation) is recovered, and the prediction
    `predict` makes from the fit is that process's."""
    rng = torch.Generator().manual_seed(0)
    a1, a2 = torch.tensor([[1.2, 0.1], [-0.1, 1.1]]), torch.tensor([[-0.4, 0.0], [0.1, -0.3]])
    b_style, c_style, bias = (
        torch.tensor([[0.3], [-0.2]]),
        torch.tensor([[0.3, -0.2], [0.25, 0.1]]),
        torch.tensor([0.05, -0.1]),
    )
    sequences = []
    for _ in range(4):
        style = torch.rand(3000, 1, generator=rng) * 2 - 1
        x = torch.zeros(3000, 2)
        for t in range(2, 3000):
            move = x[t - 2] - x[t - 1]
            x[t] = a2 @ x[t - 2] + a1 @ x[t - 1] + b_style @ style[t] + style[t] * (c_style @ move) + bias
            x[t] += 0.1 * torch.randn(2, generator=rng)
        sequences.append((x, style, None))
    weight, fitted_bias = fit_least_squares(_rows(sequences, 2, True), 9)
    torch.testing.assert_close(weight, torch.cat([a2, a1, b_style, c_style], dim=1), rtol=0, atol=0.03)
    torch.testing.assert_close(fitted_bias, bias, rtol=0, atol=0.01)
    x, style, _ = sequences[0]
    past = x.unfold(0, 2, 1)[:-1].transpose(-1, -2)  # (T - 2, 2 frames, 2 channels)
    errors = {}
    for interaction in (True, False):
        parts = ("style", "style_moves") if interaction else ("style",)
        dynamics = LinearDynamics(tau=2, pose_dim=2, style_dim=1, prediction=parts)
        weight, fitted_bias = fit_least_squares(_rows(sequences, 2, interaction), dynamics.in_features)
        with torch.no_grad():
            dynamics.weight.copy_(weight)
            dynamics.bias.copy_(fitted_bias)
            residual = dynamics(x[2:], dynamics.context(past, style[2:], None))[0]  # x - m (no scale)
            errors[interaction] = float((residual**2).mean())
    assert errors[True] < 0.011 and errors[False] > 1.15 * errors[True]  # noise variance 0.01; C unexplained


def test_style_interaction_needs_linear_dynamics():
    with pytest.raises(ConfigError, match="dynamics_style_interaction"):
        MoGlowConfig(dynamics_style_interaction=True)


def test_linear_dynamics_density_is_the_flow_of_the_residual():
    """log p(x_t) = flow log-density of x_t - W [past, style] - b (a shift: unit Jacobian)."""
    model = _model(linear_dynamics=True)
    assert model.dynamics.weight.abs().sum() > 0  # fitted by fit_dynamics
    motion, speech, style = _windows(seed=2)
    with torch.no_grad():
        ll = model.log_likelihood(motion, speech, style)
        state, stepwise = None, []
        for t in range(TAU, W - R):
            past = motion[:, t - TAU : t]
            inputs = torch.cat([past.flatten(1), (style[:, t] - model.style_mean) / model.style_std], dim=1)
            residual = motion[:, t] - inputs @ model.dynamics.weight.T - model.dynamics.bias
            cond = _frame_control(model, past, speech[:, t - TAU : t + R + 1], style[:, t])[:, None]
            z, logdet, state = model.flow(residual[:, None], cond, state)
            stepwise.append(model.prior.log_prob(z) + logdet)
    torch.testing.assert_close(torch.cat(stepwise, 1), ll, rtol=0, atol=1e-4)
    plain = _model(linear_dynamics=False)
    assert plain.window_control(motion, speech, style)[0].dynamics is None
    x = motion[:, :3]
    assert torch.equal(plain.dynamics(x, None)[0], x) and not plain.dynamics(x, None)[1].any()


def test_centred_speech_windows_ignore_a_constant_offset_per_band():
    """With speech_window_centred, a per-band offset of the speech (another microphone or
    loudness) leaves the likelihood and the frame step's control unchanged; without, it does not."""
    offset = torch.linspace(-3.0, 5.0, DA)
    motion, speech, style = _windows(seed=4, given_dim=2)
    for centred in (True, False):
        model = _model(given_dim=2, speech_window_centred=centred)
        with torch.no_grad():
            same = model.log_likelihood(motion, speech, style)
            shifted = model.log_likelihood(motion, speech + offset, style)
            stepped = model.log_likelihood(motion, speech + offset, style, frames=model.frame_flow())
            controls = [
                _frame_control(
                    model, motion[:, :TAU, 2:], a[:, : TAU + R + 1], style[:, TAU], motion[:, : TAU + R + 1, :2]
                )
                for a in (speech, speech + offset)
            ]
        torch.testing.assert_close(stepped, shifted, rtol=0, atol=1e-4)  # the frame step agrees
        assert torch.allclose(same, shifted, atol=1e-4) == centred
        assert torch.allclose(*controls, atol=1e-5) == centred
    windows = torch.randn(2, 3, 7, DA + 2)
    centred = centre_windows(windows, DA)
    torch.testing.assert_close(centred[..., :DA].mean(-2), torch.zeros(2, 3, DA), rtol=0, atol=1e-6)
    torch.testing.assert_close(centred[..., DA:], windows[..., DA:])  # the given channels are kept


def test_timing_speech_hears_when_not_how_the_voice_sounds():
    """With flow_speech="timing" the flow reads each speech frame's loudness and onset strength
    only: the bands swapped in every frame (another spectrum with the same loudness and rises)
    leave the likelihood and the frame step unchanged, with the speech drive too; with "bands"
    (the paper's) they do not."""
    perm = torch.randperm(DA, generator=torch.Generator().manual_seed(0))
    motion, speech, style = _windows(seed=4, given_dim=2)
    for flow_speech in ("timing", "bands"):
        model = _model(
            given_dim=2, flow_speech=flow_speech, speech_window_centred=True, linear_dynamics=True, speech_dynamics=True
        )
        model.set_normalisation(torch.zeros(DA), torch.ones(DA), model.style_mean, model.style_std)
        with torch.no_grad():
            same = model.log_likelihood(motion, speech, style)
            swapped = model.log_likelihood(motion, speech[..., perm], style)
            stepped = model.log_likelihood(motion, speech[..., perm], style, frames=model.frame_flow())
        torch.testing.assert_close(stepped, swapped, rtol=0, atol=1e-4)  # the frame step agrees
        assert torch.allclose(same, swapped, atol=1e-4) == (flow_speech == "timing")
        channels = 2 if flow_speech == "timing" else DA
        assert model.config.control_dim == TAU * DM + (TAU + R + 1) * (channels + 2) + S


@pytest.mark.parametrize("given_dim", [0, 2])
def test_flow_speech_none_hears_no_speech(given_dim):
    """With flow_speech="none" the flow's control holds no speech (with g = 0 its external window
    is empty): other speech leaves the likelihood and the frame step unchanged; the speech drive
    still hears it."""
    motion, speech, style = _windows(seed=5, given_dim=given_dim)
    other = torch.randn_like(speech)
    for drive in (False, True):
        model = _model(given_dim=given_dim, flow_speech="none", linear_dynamics=True, speech_dynamics=drive)
        with torch.no_grad():
            same = model.log_likelihood(motion, speech, style)
            changed = model.log_likelihood(motion, other, style)
            stepped = model.log_likelihood(motion, other, style, frames=model.frame_flow())
            int8 = model.log_likelihood(motion, other, style, frames=model.frame_flow("int8"))
        torch.testing.assert_close(stepped, changed, rtol=0, atol=1e-4)  # the frame step agrees
        torch.testing.assert_close(int8, changed, rtol=0, atol=0.05)  # so does the int8 one (no empty product)
        assert torch.allclose(same, changed, atol=1e-4) != drive
        assert model.config.control_dim == TAU * DM + (TAU + R + 1) * given_dim + S


def test_timing_windows_are_loudness_and_onset():
    windows = torch.randn(2, 3, 7, DA + 2)
    timing = timing_windows(windows, DA)
    speech = windows[..., :DA]
    torch.testing.assert_close(timing[..., 0], speech.mean(-1))
    rise = (speech[..., 1:, :] - speech[..., :-1, :]).clamp(min=0).mean(-1)
    torch.testing.assert_close(timing[..., 1], torch.cat([torch.zeros(2, 3, 1), rise], -1))
    assert torch.equal(timing[..., 2:], windows[..., DA:])  # the given channels are kept
    with pytest.raises(ConfigError, match="flow_speech"):
        MoGlowConfig(motion_dim=DM, speech_dim=DA, flow_speech="pitch")


def test_speech_dropout_zeroes_whole_speech_frames():
    cfg = MoGlowConfig(
        motion_dim=DM, speech_dim=DA, tau=TAU, lookahead=R, num_steps=2, hidden=8, data_dropout=0.0, speech_dropout=0.5
    )
    model = MoGlow(cfg, generator=0)
    motion, speech, _ = _windows(seed=3)
    clean = _conditioning(model, motion, speech, None)
    dropped = _conditioning(model, motion, speech, None, dropout=True, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(dropped[..., : TAU * DM], clean[..., : TAU * DM])  # past poses untouched
    frames = dropped[..., TAU * DM :].unflatten(-1, (TAU + R + 1, DA))
    zeroed = (frames == 0).all(-1)
    assert 0.3 < zeroed.float().mean() < 0.7
    kept = clean[..., TAU * DM :].unflatten(-1, (TAU + R + 1, DA))[~zeroed]
    torch.testing.assert_close(frames[~zeroed], kept)
    with pytest.raises(ConfigError, match="speech_dropout"):
        MoGlowConfig(motion_dim=4, speech_dim=3, speech_dropout=-0.1)


# --- speech-driven dynamics ----------------------------------------------------------------------

from moglow.model.dynamics import DRIVE_DIM, fit_gate, speech_drive  # noqa: E402


def test_speech_drive_is_loudness_and_onset_strength_and_the_fit_sees_the_models_frames():
    frames = torch.tensor([[0.0, 0.0], [1.0, 3.0], [0.0, 5.0], [2.0, 2.0]])  # t-2 .. t+1, 2 channels
    torch.testing.assert_close(speech_drive(frames), torch.tensor([2.0, 2.5, 2.0, 4.0, 2.0, 2.0]))
    model = _model(linear_dynamics=True, speech_dynamics=True)
    motion, speech, style = (x[0] for x in _windows(seed=5))
    model.fit_dynamics([(motion, speech, style)])  # the drive's statistics: over every frame
    standardised = model.standardised_speech(speech)
    padded = torch.cat([standardised[:1], standardised[:1], standardised, standardised[-1:]])  # as the rollout pads
    drives = torch.stack([speech_drive(padded[t : t + 4]) for t in range(W)])
    torch.testing.assert_close(model.dynamics.drive_mean, drives.mean(0))
    torch.testing.assert_close(model.dynamics.drive_std, drives.std(0))


def test_least_squares_recovers_a_speech_driven_process_and_its_gate():
    """x_t = A1 x_{t-1} + A2 x_{t-2} + E d_t + F d_t,0 (x_{t-1} - x_{t-2}) + exp(g . d_t + h s_t)
    noise, s_t a piecewise constant style: the prediction's drive and drive-movement columns
    (and a style column of 0) and the gate [g, h] (style_scale; g alone without) are recovered."""
    rng = torch.Generator().manual_seed(0)
    a1, a2 = torch.tensor([[1.2, 0.1], [-0.1, 1.1]]), torch.tensor([[-0.4, 0.0], [0.1, -0.3]])
    e = 0.1 * torch.randn(2, DRIVE_DIM, generator=rng)
    f = torch.tensor([[-0.3, 0.1], [0.05, -0.2]])  # how d_t,0 brakes the last movement
    gate = torch.tensor([0.6, 0.0, 0.0, -0.4, 0.0, 0.3])
    sequences = []
    for _ in range(4):
        drive = torch.randn(4000, DRIVE_DIM, generator=rng)
        style = torch.randn(20, 1, generator=rng).repeat_interleave(200, dim=0)  # (4000, 1)
        x = torch.zeros(4000, 2)
        for t in range(2, 4000):
            move = x[t - 1] - x[t - 2]
            noise = 0.1 * torch.exp(gate @ drive[t] + 0.5 * style[t, 0]) * torch.randn(2, generator=rng)
            x[t] = a2 @ x[t - 2] + a1 @ x[t - 1] + e @ drive[t] + drive[t, 0] * (f @ move) + noise
        sequences.append((x, style, drive))
    rows = _rows(sequences, 2)  # [past, style, drive, drive (x) move]
    scaled = [(torch.cat([c, d[2:], s[2:]], 1), y) for (c, y), (_, s, d) in zip(rows, sequences)]  # + [drive, style]
    weight, bias = fit_least_squares(rows, 5 + DRIVE_DIM * 3)
    products = torch.zeros(2, DRIVE_DIM * 2)
    products[:, :2] = f  # columns ordered drive channel by channel
    expected = torch.cat([a2, a1, torch.zeros(2, 1), e, products], dim=1)
    torch.testing.assert_close(weight, expected, rtol=0, atol=0.03)
    torch.testing.assert_close(
        fit_gate(scaled, weight, bias), torch.cat([gate, torch.tensor([0.5])]), rtol=0, atol=0.05
    )
    unscaled = [(c[:, :-1], y) for c, y in scaled]
    torch.testing.assert_close(fit_gate(unscaled, weight, bias), gate, rtol=0, atol=0.05)  # the drive alone


@pytest.mark.parametrize("style_scale", [False, True])
def test_speech_dynamics_density_against_brute_force(style_scale):
    """log p(x_t) = log N(z) + log |det dz/dx_t| (the Jacobian by autograd) where z is the flow
    of (x_t - m_t) exp(-g . d_t) (style_scale: exp(-g . [d_t, s_t])), m_t = W [past, s, d,
    d (x) move] + b with d computed here (the first frame of a window, whose recurrent state
    starts from zeros)."""
    model = _model(linear_dynamics=True, speech_dynamics=True, dynamics_style_scale=style_scale)
    assert model.dynamics.gate.abs().sum() > 0 and model.dynamics.drive_std.ne(1).all()  # fitted
    motion, speech, style = _windows(seed=2)
    t = TAU
    past, window = motion[:, t - TAU : t], speech[:, t - TAU : t + R + 1]
    standardised = (window - model.speech_mean) / model.speech_std
    drive = (speech_drive(standardised[:, TAU - 2 : TAU + 2]) - model.dynamics.drive_mean) / model.dynamics.drive_std
    move = past[:, -1] - past[:, -2]
    s_t = (style[:, t] - model.style_mean) / model.style_std
    inputs = torch.cat([past.flatten(1), s_t, drive, (drive[:, :, None] * move[:, None]).flatten(1)], 1)
    mean = inputs @ model.dynamics.weight.T + model.dynamics.bias
    scaled_by = torch.cat([drive, s_t], 1) if style_scale else drive
    assert model.dynamics.gate.shape == (scaled_by.shape[1],) and model.dynamics.gate[DRIVE_DIM:].ne(0).all()
    scale = torch.exp(scaled_by @ model.dynamics.gate)
    cond = _frame_control(model, past, window, style[:, t])[:, None]

    def latent(x_t, b):
        return model.flow(((x_t - mean[b]) / scale[b])[None, None], cond[b : b + 1], None)[0][0, 0]

    with torch.no_grad():
        ll = model.log_likelihood(motion[:, : t + R + 1], speech[:, : t + R + 1], style[:, : t + R + 1])[:, 0]
    for b in range(B):
        x_t = motion[b, t]
        jacobian = torch.autograd.functional.jacobian(lambda x: latent(x, b), x_t)
        expected = model.prior.log_prob(latent(x_t, b)[None, None])[0, 0] + torch.linalg.slogdet(jacobian)[1]
        torch.testing.assert_close(ll[b], expected.detach(), rtol=0, atol=1e-4)


def _shift(model, speech):
    """The loudness shift `match_level` finds for raw speech (T, Da)."""
    return model.match_level(speech)[1]


def test_the_fit_records_the_speech_levels_and_the_shift_matches_a_recording_to_them():
    model = _model(linear_dynamics=True, speech_dynamics=True)
    fit = torch.cat([_windows(seed=10 + k)[1] for k in range(6)]).flatten(0, 1)  # the fit's speech, raw
    loudness = ((fit - model.speech_mean) / model.speech_std).mean(-1)
    pause, speaking = model.dynamics.levels.tolist()
    assert pause == pytest.approx(float(loudness.quantile(0.1)), abs=1e-5)
    assert speaking == pytest.approx(float(loudness.quantile(0.9)), abs=1e-5)
    assert _shift(model, fit) == pytest.approx(0.0, abs=1e-5)
    louder = fit + 0.3 * model.speech_std  # every standardised channel 0.3 up: the loudness too
    assert _shift(model, louder) == pytest.approx(-0.3, abs=1e-5)
    assert _shift(model, fit - 0.3 * model.speech_std) == pytest.approx(0.3, abs=1e-5)  # quieter: raised
    all_pause = (model.speech_mean + pause * model.speech_std).expand_as(fit)  # every frame at the training pauses
    assert _shift(model, all_pause) == pytest.approx(0.0, abs=1e-5)  # pauses are not raised to speech
    reach = speaking - pause  # never more than the training speech's pauses-to-speaking range
    assert _shift(model, fit - 10 * reach * model.speech_std) == pytest.approx(reach, abs=1e-5)
    assert _shift(model, fit + 10 * reach * model.speech_std) == pytest.approx(-reach, abs=1e-5)
    assert _shift(_model(linear_dynamics=True), fit) == 0.0 == _shift(_model(), fit)
    shifted, shift = model.match_level(louder)
    torch.testing.assert_close(shifted, louder + shift * model.speech_std)  # the features move, in raw units


def test_speech_dynamics_needs_linear_dynamics_and_the_frames_it_reads():
    with pytest.raises(ConfigError, match="speech_dynamics.*linear_dynamics"):
        MoGlowConfig(speech_dynamics=True)
    with pytest.raises(ConfigError, match="dynamics_style_scale.*speech_dynamics"):
        MoGlowConfig(linear_dynamics=True, dynamics_style_scale=True)
    with pytest.raises(ConfigError, match="dynamics_style_scale.*a style.*style_dim = 0"):
        MoGlowConfig(motion_dim=9, speech_dim=4, linear_dynamics=True, speech_dynamics=True, dynamics_style_scale=True)
    for short in ({"lookahead": 0}, {"tau": 1}):
        with pytest.raises(ConfigError, match="tau >= 2 and lookahead >= 1"):
            MoGlowConfig(linear_dynamics=True, speech_dynamics=True, **short)
