"""MoGlow: config, control layout, data dropout, teacher forcing vs the step-by-step path."""

import pytest
import torch

from moglow.errors import ConfigError
from moglow.model.config import MoGlowConfig
from moglow.model.control import assemble, centre_windows, window_blocks
from moglow.model.dynamics import LinearDynamics, condition, fit_least_squares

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


# --- the network -------------------------------------------------------------------------------

from moglow.model.moglow import MoGlow  # noqa: E402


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
    cond = model.conditioning(motion, speech, style)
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
        state = model.begin(B, "cpu")
        stepwise = []
        for t in range(TAU, W - R):
            cond = model.frame_control(motion[:, t - TAU : t], speech[:, t - TAU : t + R + 1], style[:, t])
            z, logdet, state = model.flow(motion[:, t : t + 1], cond, state)
            stepwise.append(model.prior.log_prob(z) + logdet)
    torch.testing.assert_close(torch.cat(stepwise, 1), ll, rtol=0, atol=1e-4)


@pytest.mark.parametrize("given_dim,linear_dynamics", [(0, False), (3, False), (3, True), (3, "speech")])
def test_step_inverts_the_teacher_forced_path(given_dim, linear_dynamics):
    """step at temperature 0 gives the pose whose latent is 0, with the same next state."""
    model = _model(
        given_dim=given_dim, linear_dynamics=bool(linear_dynamics), speech_dynamics=linear_dynamics == "speech"
    )
    motion, speech, style = _windows(seed=3, given_dim=given_dim)
    given, pose = model.split(motion)
    t = TAU + 4
    past, window, style_t = pose[:, t - TAU : t], speech[:, t - TAU : t + R + 1], style[:, t]
    given_window = given[:, t - TAU : t + R + 1] if given_dim else None
    with torch.no_grad():
        state0 = model.begin(B, "cpu")
        x_t, state = model.step(past, window, style_t, state0, temperature=0.0, given_window=given_window)
        mean, log_scale = model.dynamics_of(past, model._style(style_t), model._speech(window))
        z, _, state_fwd = model.flow(
            ((x_t - mean) * torch.exp(-torch.as_tensor(log_scale)))[:, None],
            model.frame_control(past, window, style_t, given_window),
            state0,
        )
    torch.testing.assert_close(z, torch.zeros_like(z), rtol=0, atol=1e-4)
    for (h, c), (h2, c2) in zip(state, state_fwd):
        torch.testing.assert_close(h, h2)
        torch.testing.assert_close(c, c2)


def test_given_channels_are_controls_not_samples():
    """FB-C: the first channels enter the control next to the speech, r frames ahead, and
    only the others are modelled."""
    model = _model(given_dim=3)
    assert model.config.pose_dim == DM and model.config.control_dim == TAU * DM + (TAU + R + 1) * (DA + 3) + S
    motion, speech, style = _windows(seed=9, given_dim=3)
    with torch.no_grad():
        cond = model.conditioning(motion, speech, style)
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
    with pytest.raises(ValueError, match="given"):
        model.frame_control(past, window, style[:, 0])
    with pytest.raises(ValueError, match="2 channels; this model takes 3"):
        model.frame_control(past, window, style[:, 0], given_window=motion[:, : TAU + R + 1, :2])
    with pytest.raises(ValueError, match="this model takes 0"):
        _model().frame_control(past, window, style[:, 0], given_window=motion[:, : TAU + R + 1, :3])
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
    weight, fitted_bias = fit_least_squares(sequences, tau=2, ridge=1e-6)
    torch.testing.assert_close(weight, torch.cat([a2, a1, b_style], dim=1), rtol=0, atol=0.02)
    torch.testing.assert_close(fitted_bias, bias, rtol=0, atol=0.01)
    with pytest.raises(ValueError, match="longer than tau"):
        fit_least_squares([(x[:2], None, None)], tau=2)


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
    weight, fitted_bias = fit_least_squares(sequences, tau=2, interaction=True)
    torch.testing.assert_close(weight, torch.cat([a2, a1, b_style, c_style], dim=1), rtol=0, atol=0.03)
    torch.testing.assert_close(fitted_bias, bias, rtol=0, atol=0.01)
    x, style, _ = sequences[0]
    past = x.unfold(0, 2, 1)[:-1].transpose(-1, -2)  # (T - 2, 2 frames, 2 channels)
    errors = {}
    for interaction in (True, False):
        dynamics = LinearDynamics(tau=2, pose_dim=2, style_dim=1, interaction=interaction)
        with torch.no_grad():
            dynamics.weight.copy_(fit_least_squares(sequences, tau=2, interaction=interaction)[0])
            dynamics.bias.copy_(fit_least_squares(sequences, tau=2, interaction=interaction)[1])
            errors[interaction] = float(((condition(dynamics, past, style[2:], None)[0] - x[2:]) ** 2).mean())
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
        state, stepwise = model.begin(B, "cpu"), []
        for t in range(TAU, W - R):
            past = motion[:, t - TAU : t]
            inputs = torch.cat([past.flatten(1), model._style(style[:, t])], dim=1)
            residual = motion[:, t] - inputs @ model.dynamics.weight.T - model.dynamics.bias
            cond = model.frame_control(past, speech[:, t - TAU : t + R + 1], style[:, t])
            z, logdet, state = model.flow(residual[:, None], cond, state)
            stepwise.append(model.prior.log_prob(z) + logdet)
    torch.testing.assert_close(torch.cat(stepwise, 1), ll, rtol=0, atol=1e-4)
    plain = _model(linear_dynamics=False)
    assert plain.dynamics is None and plain.dynamics_of(motion[:, :TAU], None, None) == (0.0, 0.0)


def test_centred_speech_windows_ignore_a_constant_offset_per_band():
    """With speech_window_centred, a per-band offset of the speech (another microphone or
    loudness) leaves the likelihood and the frame step's control unchanged; without, it does not."""
    from moglow.synthesis.frame_step import FrameStep

    offset = torch.linspace(-3.0, 5.0, DA)
    motion, speech, style = _windows(seed=4, given_dim=2)
    for centred in (True, False):
        model = _model(given_dim=2, speech_window_centred=centred)
        with torch.no_grad():
            same = model.log_likelihood(motion, speech, style)
            shifted = model.log_likelihood(motion, speech + offset, style)
            stepped = FrameStep(model).log_likelihood(motion, speech + offset, style)
            controls = [
                model.frame_control(
                    motion[:, :TAU, 2:], a[:, : TAU + R + 1], style[:, TAU], motion[:, : TAU + R + 1, :2]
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


def test_speech_dropout_zeroes_whole_speech_frames():
    cfg = MoGlowConfig(
        motion_dim=DM, speech_dim=DA, tau=TAU, lookahead=R, num_steps=2, hidden=8, data_dropout=0.0, speech_dropout=0.5
    )
    model = MoGlow(cfg, generator=0)
    motion, speech, _ = _windows(seed=3)
    clean = model.conditioning(motion, speech, None)
    dropped = model.conditioning(motion, speech, None, dropout=True, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(dropped[..., : TAU * DM], clean[..., : TAU * DM])  # past poses untouched
    frames = dropped[..., TAU * DM :].unflatten(-1, (TAU + R + 1, DA))
    zeroed = (frames == 0).all(-1)
    assert 0.3 < zeroed.float().mean() < 0.7
    kept = clean[..., TAU * DM :].unflatten(-1, (TAU + R + 1, DA))[~zeroed]
    torch.testing.assert_close(frames[~zeroed], kept)
    with pytest.raises(ConfigError, match="speech_dropout"):
        MoGlowConfig(motion_dim=4, speech_dim=3, speech_dropout=-0.1)


# --- speech-driven dynamics ----------------------------------------------------------------------

from moglow.model.dynamics import DRIVE_DIM, fit_gate, sequence_drive, speech_drive  # noqa: E402


def test_speech_drive_is_loudness_and_onset_strength_and_the_fit_sees_the_models_frames():
    frames = torch.tensor([[0.0, 0.0], [1.0, 3.0], [0.0, 5.0], [2.0, 2.0]])  # t-2 .. t+1, 2 channels
    torch.testing.assert_close(speech_drive(frames), torch.tensor([2.0, 2.5, 2.0, 4.0, 2.0, 2.0]))
    speech = torch.randn(40, DA, generator=torch.Generator().manual_seed(0))
    drive = sequence_drive(speech)
    assert drive.shape == (40, DRIVE_DIM)
    for t in range(2, 39):  # where frames t-2 .. t+1 exist, the fit's drive is the frames' drive
        torch.testing.assert_close(drive[t], speech_drive(speech[t - 2 : t + 2]))
    torch.testing.assert_close(drive[39], speech_drive(torch.cat([speech[37:], speech[-1:]])))  # end padded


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
    weight, bias = fit_least_squares(sequences, tau=2)
    products = torch.zeros(2, DRIVE_DIM * 2)
    products[:, :2] = f  # columns ordered drive channel by channel
    expected = torch.cat([a2, a1, torch.zeros(2, 1), e, products], dim=1)
    torch.testing.assert_close(weight, expected, rtol=0, atol=0.03)
    torch.testing.assert_close(
        fit_gate(sequences, 2, weight, bias, style_scale=True),
        torch.cat([gate, torch.tensor([0.5])]),
        rtol=0,
        atol=0.05,
    )
    torch.testing.assert_close(fit_gate(sequences, 2, weight, bias), gate, rtol=0, atol=0.05)  # the drive alone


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
    drive = (speech_drive(model._speech(window)[:, TAU - 2 : TAU + 2]) - model.dynamics.drive_mean) / (
        model.dynamics.drive_std
    )
    move = past[:, -1] - past[:, -2]
    s_t = model._style(style[:, t])
    inputs = torch.cat([past.flatten(1), s_t, drive, (drive[:, :, None] * move[:, None]).flatten(1)], 1)
    mean = inputs @ model.dynamics.weight.T + model.dynamics.bias
    scaled_by = torch.cat([drive, s_t], 1) if style_scale else drive
    assert model.dynamics.gate.shape == (scaled_by.shape[1],) and model.dynamics.gate[DRIVE_DIM:].ne(0).all()
    scale = torch.exp(scaled_by @ model.dynamics.gate)
    cond = model.frame_control(past, window, style[:, t])

    def latent(x_t, b):
        return model.flow(((x_t - mean[b]) / scale[b])[None, None], cond[b : b + 1], model.begin(1))[0][0, 0]

    with torch.no_grad():
        ll = model.log_likelihood(motion[:, : t + R + 1], speech[:, : t + R + 1], style[:, : t + R + 1])[:, 0]
    for b in range(B):
        x_t = motion[b, t]
        jacobian = torch.autograd.functional.jacobian(lambda x: latent(x, b), x_t)
        expected = model.prior.log_prob(latent(x_t, b)[None, None])[0, 0] + torch.linalg.slogdet(jacobian)[1]
        torch.testing.assert_close(ll[b], expected.detach(), rtol=0, atol=1e-4)


def test_the_fit_records_the_speech_levels_and_the_shift_matches_a_recording_to_them():
    model = _model(linear_dynamics=True, speech_dynamics=True)
    fit = torch.cat([_windows(seed=10 + k)[1] for k in range(6)]).flatten(0, 1)  # the fit's speech, raw
    loudness = model._speech(fit).mean(-1)
    pause, speaking = model.dynamics.levels.tolist()
    assert pause == pytest.approx(float(loudness.quantile(0.1)), abs=1e-5)
    assert speaking == pytest.approx(float(loudness.quantile(0.9)), abs=1e-5)
    assert model.level_shift(fit) == pytest.approx(0.0, abs=1e-5)
    louder = fit + 0.3 * model.speech_std  # every standardised channel 0.3 up: the loudness too
    assert model.level_shift(louder) == pytest.approx(-0.3, abs=1e-5)
    assert model.level_shift(fit - 0.3 * model.speech_std) == pytest.approx(0.3, abs=1e-5)  # quieter: raised
    all_pause = (model.speech_mean + pause * model.speech_std).expand_as(fit)  # every frame at the training pauses
    assert model.level_shift(all_pause) == pytest.approx(0.0, abs=1e-5)  # pauses are not raised to speech
    reach = speaking - pause  # never more than the training speech's pauses-to-speaking range
    assert model.level_shift(fit - 10 * reach * model.speech_std) == pytest.approx(reach, abs=1e-5)
    assert model.level_shift(fit + 10 * reach * model.speech_std) == pytest.approx(-reach, abs=1e-5)
    assert _model(linear_dynamics=True).level_shift(fit) == 0.0 == _model().level_shift(fit)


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
