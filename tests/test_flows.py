"""moglow.flows: invertibility, exact log-determinants, streaming state, initialisation, priors."""

import pytest
import torch
from scipy import stats
from torch import nn

from moglow.flows import (
    CONDITIONERS,
    ActNorm,
    AffineCoupling,
    FlowStack,
    FrameFlow,
    GaussianPrior,
    InvertibleLinear,
    InvertibleLinearLU,
    StudentTPrior,
    cached_weights,
    data_init,
)
from moglow.training.precision import fast_cpu_bf16

COND_DIM = 3


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Tiny tensors: intra-op threads only add synchronisation, which stalls on a busy machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def perturb(module: nn.Module, seed: int = 0, scale: float = 0.3) -> nn.Module:
    """Move every parameter (zero-initialised output layers included) off its initial value."""
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for parameter in module.parameters():
            parameter.add_(scale * torch.randn(parameter.shape, generator=generator))
    return module


def inputs(dim, batch=3, frames=5, seed=1, dtype=torch.float32):
    generator = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, frames, dim, generator=generator, dtype=dtype)
    cond = torch.randn(batch, frames, COND_DIM, generator=generator, dtype=dtype)
    return x, cond


def coupling(dim, kind, seed=0):
    in_features, out_features = AffineCoupling.conditioner_features(dim, COND_DIM)
    conditioner = CONDITIONERS[kind](in_features, out_features, hidden=8, layers=2, generator=seed)
    return AffineCoupling(dim, COND_DIM, conditioner)


LAYER_NAMES = [
    "actnorm",
    "lu",
    "plain",
    *(f"coupling-{kind}" for kind in CONDITIONERS),
    *(f"stack-{kind}-{linear}" for kind in CONDITIONERS for linear in ("lu", "plain")),
]


def make_layer(name, dim):
    """One of `LAYER_NAMES` (stacks: stack-conditioner-linear), with non-identity parameters."""
    if name == "actnorm":
        return perturb(ActNorm(dim))
    if name in ("lu", "plain"):
        linear = InvertibleLinearLU if name == "lu" else InvertibleLinear
        return perturb(linear(dim, generator=0), scale=0.1)
    kind, _, linear = name.partition("-")[2].partition("-")
    if name.startswith("coupling"):
        return perturb(coupling(dim, kind))
    stack = FlowStack(dim, COND_DIM, 3, kind, hidden=8, layers=2, linear=linear, generator=0)
    return perturb(stack, scale=0.1)


@pytest.mark.parametrize("name", LAYER_NAMES)
@pytest.mark.parametrize("dim", [5, 6])
def test_reverse_inverts_forward_and_negates_logdet(name, dim):
    layer = make_layer(name, dim)
    x, cond = inputs(dim)
    y, logdet, _ = layer(x, cond)
    assert y.shape == x.shape and logdet.shape == x.shape[:2]
    assert not torch.allclose(y, x, atol=1e-2), "parameters should make the layer non-trivial"
    x_back, logdet_back, _ = layer.reverse(y, cond)
    torch.testing.assert_close(x_back, x, atol=1e-4, rtol=0)
    torch.testing.assert_close(logdet_back, -logdet, atol=1e-4, rtol=0)


def _jacobian(layer, x, cond):
    """Full Jacobian (T*D, T*D) of the layer on one sequence x (1, T, D)."""
    frames, dim = x.shape[1:]
    jacobian = torch.autograd.functional.jacobian(lambda v: layer(v, cond)[0], x)
    return jacobian.reshape(frames * dim, frames * dim)


@pytest.mark.parametrize("name", LAYER_NAMES)
@pytest.mark.parametrize("dim", [4, 5, 6])
@pytest.mark.parametrize("frames", [1, 3])
def test_logdet_equals_autograd_log_abs_det_jacobian(name, dim, frames):
    layer = make_layer(name, dim).double()
    x, cond = inputs(dim, batch=1, frames=frames, dtype=torch.float64)
    jacobian = _jacobian(layer, x, cond)
    logdet = layer(x, cond)[1][0]
    # Frame t depends on frames <= t only: the Jacobian is block lower-triangular, so each
    # frame's logdet is that of its diagonal block and their sum is log|det J|.
    blocks = jacobian.reshape(frames, dim, frames, dim).permute(0, 2, 1, 3)
    for t in range(frames):
        torch.testing.assert_close(blocks[t, t + 1 :], torch.zeros_like(blocks[t, t + 1 :]))
        torch.testing.assert_close(torch.linalg.slogdet(blocks[t, t]).logabsdet, logdet[t])
    torch.testing.assert_close(torch.linalg.slogdet(jacobian).logabsdet, logdet.sum())


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_recurrent_stack_makes_later_frames_depend_on_earlier(kind):
    layer = make_layer(f"stack-{kind}-lu", 4).double()
    x, cond = inputs(4, batch=1, frames=3, dtype=torch.float64)
    blocks = _jacobian(layer, x, cond).reshape(3, 4, 3, 4).permute(0, 2, 1, 3)
    assert blocks[2, 0].abs().max() > 1e-3 and blocks[1, 0].abs().max() > 1e-3


@pytest.mark.parametrize("kind", ["lstm", "gru", "mlp"])
def test_sequence_in_one_call_equals_frame_by_frame_with_carried_state(kind):
    stack = make_layer(f"stack-{kind}-lu", 5)
    x, cond = inputs(5, frames=6)
    y, logdet, final = stack(x, cond)
    state, ys, logdets = None, [], []
    for t in range(x.shape[1]):
        y_t, logdet_t, state = stack(x[:, t : t + 1], cond[:, t : t + 1], state)
        ys.append(y_t)
        logdets.append(logdet_t)
    torch.testing.assert_close(torch.cat(ys, 1), y, atol=1e-5, rtol=0)
    torch.testing.assert_close(torch.cat(logdets, 1), logdet, atol=1e-5, rtol=0)
    torch.testing.assert_close(state, final, atol=1e-5, rtol=0)

    x_back, logdet_back, final_back = stack.reverse(y, cond)
    state, xs = None, []
    with cached_weights(stack):
        for t in range(y.shape[1]):
            x_t, _, state = stack.reverse(y[:, t : t + 1], cond[:, t : t + 1], state)
            xs.append(x_t)
    torch.testing.assert_close(torch.cat(xs, 1), x_back, atol=1e-5, rtol=0)
    torch.testing.assert_close(state, final_back, atol=1e-5, rtol=0)
    torch.testing.assert_close(x_back, x, atol=1e-4, rtol=0)


def test_sequences_in_a_batch_are_independent():
    stack = make_layer("stack-lstm-lu", 5)
    x, cond = inputs(5, batch=3)
    y, logdet, _ = stack(x, cond)
    y_one, logdet_one, _ = stack(x[1:2], cond[1:2])
    torch.testing.assert_close(y_one, y[1:2], atol=1e-5, rtol=0)
    torch.testing.assert_close(logdet_one, logdet[1:2], atol=1e-5, rtol=0)


def test_stack_rejects_state_of_wrong_length():
    stack = FlowStack(4, COND_DIM, 3, hidden=8, generator=0)
    x, cond = inputs(4)
    with pytest.raises(ValueError, match="3 steps"):
        stack(x, cond, state=(None, None))


@pytest.mark.parametrize("option", [{"conditioner": "transformer"}, {"linear": "householder"}])
def test_stack_rejects_unknown_names(option):
    with pytest.raises(ValueError, match="choose one of"):
        FlowStack(4, COND_DIM, 2, **option)


@pytest.mark.parametrize("kind", list(CONDITIONERS))
@pytest.mark.parametrize("dim", [5, 6])
def test_new_coupling_is_exactly_the_identity(kind, dim):
    layer = coupling(dim, kind)
    x, cond = inputs(dim)
    y, logdet, _ = layer(x, cond)
    assert torch.equal(y, x) and torch.equal(logdet, torch.zeros_like(logdet))
    x_back, logdet_back, _ = layer.reverse(x, cond)
    assert torch.equal(x_back, x) and torch.equal(logdet_back, torch.zeros_like(logdet_back))


def test_coupling_without_control():
    in_features, out_features = AffineCoupling.conditioner_features(5, 0)
    conditioner = CONDITIONERS["lstm"](in_features, out_features, 8, 1, generator=0)
    layer = perturb(AffineCoupling(5, 0, conditioner))
    x, _ = inputs(5)
    y, logdet, _ = layer(x)
    torch.testing.assert_close(layer.reverse(y)[0], x, atol=1e-5, rtol=0)


@pytest.mark.parametrize("raw", [1e3, -1e3])
def test_coupling_scale_saturates_at_its_bounds(raw):
    layer = coupling(4, "mlp")
    with torch.no_grad():
        layer.conditioner.net[-1].bias.fill_(raw)
    x, cond = inputs(4)
    _, logdet, _ = layer(x, cond)
    # scale -> (1 + eps) / (sigmoid(2) + eps) above and eps / (sigmoid(2) + eps) below.
    at_zero = torch.sigmoid(torch.tensor(2.0)) + 1e-6
    bound = (1.0 + 1e-6) / at_zero if raw > 0 else 1e-6 / at_zero
    torch.testing.assert_close(logdet, (2 * torch.log(bound)).expand_as(logdet))


def test_coupling_trains_after_running_under_inference_mode():
    in_features, out_features = AffineCoupling.conditioner_features(4, COND_DIM)
    conditioner = CONDITIONERS["mlp"](in_features, out_features, hidden=8, layers=1, generator=0)
    layer = perturb(AffineCoupling(4, COND_DIM, conditioner, eps=3.5e-6))  # an eps no other test uses
    x, cond = inputs(4)
    with torch.inference_mode():
        first, _, _ = layer(x, cond)
    y, logdet, _ = layer(x, cond)
    (y.square().sum() + logdet.sum()).backward()
    assert torch.equal(y.detach(), first)
    assert all(p.grad is not None for p in layer.parameters())


def _actnorm_inputs(stack, x, cond):
    """The input each ActNorm of the stack sees in a forward pass, in step order."""
    seen = []
    hooks = [
        step.actnorm.register_forward_hook(lambda m, args, out: seen.append(out[0].detach())) for step in stack.steps
    ]
    stack(x, cond)
    for hook in hooks:
        hook.remove()
    return seen


def test_data_init_gives_each_actnorm_zero_mean_unit_variance_outputs():
    stack = perturb(FlowStack(5, COND_DIM, 4, hidden=8, generator=0), scale=0.2)
    for step in stack.steps:
        step.actnorm.initialized.fill_(False)
    x, cond = inputs(5, batch=8, frames=20)
    x = 3.0 * x + torch.arange(5.0)
    assert data_init(stack, x, cond) == 4
    outputs = _actnorm_inputs(stack, x, cond)
    for out in outputs:
        flat = out.reshape(-1, 5)
        torch.testing.assert_close(flat.mean(0), torch.zeros(5), atol=1e-5, rtol=0)
        torch.testing.assert_close(flat.std(0, correction=0), torch.ones(5), atol=1e-4, rtol=0)
    assert all(step.actnorm.initialized for step in stack.steps)


def test_data_init_is_recorded_in_the_state_dict_and_not_repeated():
    stack = FlowStack(4, COND_DIM, 2, hidden=8, generator=0)
    x, cond = inputs(4)
    assert not stack.steps[0].actnorm.initialized
    assert data_init(stack, 2.0 * x + 1.0, cond) == 2
    before = {k: v.clone() for k, v in stack.state_dict().items()}
    assert data_init(stack, x, cond) == 0
    assert all(torch.equal(v, stack.state_dict()[k]) for k, v in before.items())

    restored = FlowStack(4, COND_DIM, 2, hidden=8, generator=1)
    restored.load_state_dict(stack.state_dict())
    assert data_init(restored, x, cond) == 0
    torch.testing.assert_close(restored(x, cond)[0], stack(x, cond)[0])


def test_new_actnorm_is_the_identity():
    x, _ = inputs(4)
    y, logdet, _ = ActNorm(4)(x)
    assert torch.equal(y, x) and torch.equal(logdet, torch.zeros(3, 5))


@pytest.mark.parametrize("linear", [InvertibleLinearLU, InvertibleLinear])
def test_linear_starts_orthogonal_and_is_reproducible(linear):
    weight = linear(6, generator=3).weight()
    torch.testing.assert_close(weight @ weight.T, torch.eye(6), atol=1e-5, rtol=0)
    torch.testing.assert_close(linear(6, generator=3).weight(), weight, atol=0, rtol=0)
    assert not torch.allclose(linear(6, generator=4).weight(), weight)


@pytest.mark.parametrize("linear", ["lu", "plain"])
def test_linear_weight_inverse_and_log_det_agree(linear):
    layer = make_layer(linear, 6)
    weight = layer.weight()
    torch.testing.assert_close(layer.inverse_weight() @ weight, torch.eye(6), atol=1e-5, rtol=0)
    log_abs_det = torch.linalg.slogdet(weight).logabsdet
    torch.testing.assert_close(layer.log_abs_det(), log_abs_det, atol=1e-5, rtol=0)


def test_lu_weight_is_permuted_lower_times_upper():
    layer = make_layer("lu", 5)
    lower = torch.tril(layer.lower, -1) + torch.eye(5)
    upper = torch.triu(layer.upper, 1) + torch.diag(layer.sign * layer.log_abs_diag.exp())
    torch.testing.assert_close(layer.weight(), layer.permutation @ lower @ upper)
    assert set(layer.state_dict()) == {"permutation", "sign", "lower", "upper", "log_abs_diag"}


def test_cached_weights_computes_once_per_block_and_never_goes_stale():
    layer = make_layer("lu", 5)
    x, _ = inputs(5)
    outside = layer.reverse(x)[0]
    assert layer.weight() is not layer.weight()
    with cached_weights(layer):
        assert layer.weight() is layer.weight() and layer.inverse_weight() is layer.inverse_weight()
        torch.testing.assert_close(layer.reverse(x)[0], outside, atol=0, rtol=0)
    with torch.no_grad():
        layer.log_abs_diag.add_(0.5)
    assert not torch.allclose(layer.reverse(x)[0], outside)


@pytest.mark.parametrize(
    "name",
    [
        "stack-mlp-lu",
        pytest.param(
            "stack-lstm-lu",
            marks=pytest.mark.skipif(
                not fast_cpu_bf16(), reason="oneDNN has no bf16 LSTM on a CPU without bf16 instructions"
            ),
        ),
    ],
)
def test_under_autocast_only_conditioners_lose_precision(name):
    stack = make_layer(name, 5)
    x, cond = inputs(5)
    y_full, logdet_full, _ = stack(x, cond)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert stack.steps[0].linear.weight().dtype == torch.float32
        y, logdet, _ = stack(x, cond)
        x_back, logdet_back, _ = stack.reverse(y, cond)
    assert y.dtype == logdet.dtype == torch.float32
    torch.testing.assert_close(y, y_full, atol=0.05, rtol=0.05)
    torch.testing.assert_close(logdet, logdet_full, atol=0.05, rtol=0.05)
    # The bf16 conditioner sees the same inputs both ways, so the map stays exactly invertible.
    torch.testing.assert_close(x_back, x, atol=1e-4, rtol=0)
    torch.testing.assert_close(logdet_back, -logdet, atol=1e-4, rtol=0)


def test_construction_is_reproducible_with_a_seed():
    first = FlowStack(5, COND_DIM, 3, "lstm", hidden=8, generator=7).state_dict()
    second = FlowStack(5, COND_DIM, 3, "lstm", hidden=8, generator=7).state_dict()
    other = FlowStack(5, COND_DIM, 3, "lstm", hidden=8, generator=8).state_dict()
    assert all(torch.equal(first[k], second[k]) for k in first)
    name = "steps.0.coupling.conditioner.rnn.weight_ih_l0"
    assert not torch.equal(first[name], other[name])


def test_priors_log_prob_matches_torch_distributions():
    z = 2.0 * torch.randn(3, 4, 5, generator=torch.Generator().manual_seed(0))
    expected = torch.distributions.Normal(0.0, 1.0).log_prob(z).sum(-1)
    torch.testing.assert_close(GaussianPrior(5).log_prob(z), expected)
    for dof in (1.5, 5.0):
        expected = torch.distributions.StudentT(dof).log_prob(z).sum(-1)
        torch.testing.assert_close(StudentTPrior(5, dof).log_prob(z), expected)


@pytest.mark.parametrize("prior", [GaussianPrior(4), StudentTPrior(4, 1.5), StudentTPrior(4, 5.0)])
def test_prior_sampling_is_reproducible_and_temperature_scales(prior):
    def draw(seed, temperature=1.0):
        return prior.sample((2, 3), torch.Generator().manual_seed(seed), temperature)

    z = draw(0)
    assert z.shape == (2, 3, 4) and z.dtype == torch.float32
    assert torch.equal(draw(0), z) and not torch.allclose(draw(1), z)
    torch.testing.assert_close(draw(0, temperature=0.5), 0.5 * z)


@pytest.mark.parametrize("dof", [0.8, 1.5, 5.0])
def test_student_t_samples_follow_the_distribution(dof):
    z = StudentTPrior(1, dof).sample((20000,), torch.Generator().manual_seed(0))
    assert stats.kstest(z[:, 0].numpy(), stats.t(dof).cdf).pvalue > 1e-3


def test_gaussian_samples_follow_the_distribution():
    z = GaussianPrior(1).sample((20000,), torch.Generator().manual_seed(0), temperature=0.7)
    assert stats.kstest(z[:, 0].numpy(), stats.norm(scale=0.7).cdf).pvalue > 1e-3


# --- FrameFlow: the fast single-frame path ----------------------------------------------------

FRAME_COND = 7


def _frame_stack(kind, layers, seed=0):
    stack = FlowStack(5, FRAME_COND, 3, kind, hidden=8, layers=layers, generator=seed)
    return perturb(stack, seed=seed, scale=0.2)


@pytest.mark.parametrize("kind", list(CONDITIONERS))
@pytest.mark.parametrize("layers", [1, 2])
def test_frame_flow_equals_the_stack_frame_by_frame(kind, layers):
    stack = _frame_stack(kind, layers)
    groups = [[0, 1, 5, 6], [2, 3, 4]]  # any partition of the control channels
    fast = FrameFlow(stack, groups)
    y, cond = (torch.randn(3, 6, d, generator=torch.Generator().manual_seed(4)) for d in (5, FRAME_COND))
    state, fast_state, forward_state = None, fast.begin(3), fast.begin(3)
    with cached_weights(stack):
        for t in range(y.shape[1]):
            x_t, logdet_t, state = stack.reverse(y[:, t : t + 1], cond[:, t : t + 1], state)
            control = sum(fast.project(cond[:, t, g], i) for i, g in enumerate(groups))
            got, logdet, fast_state = fast.reverse(y[:, t], control, fast_state)
            torch.testing.assert_close(got, x_t[:, 0], atol=1e-5, rtol=0)
            torch.testing.assert_close(logdet, logdet_t[:, 0], atol=1e-5, rtol=0)
            back, forward_logdet, forward_state = fast(got, control, forward_state)
            torch.testing.assert_close(back, y[:, t], atol=1e-5, rtol=0)
            torch.testing.assert_close(forward_logdet, -logdet, atol=1e-5, rtol=0)


@pytest.mark.parametrize("fast", [False, True], ids=["StackFrames", "FrameFlow"])
def test_frame_flows_share_one_interface_and_sequence_forward_is_the_stack(fast):
    """StackFrames (the stack behind the frame interface) and FrameFlow give the stack's frames,
    and `sequence_forward` through either equals the stack's forward over the sequence."""
    from moglow.flows import StackFrames, sequence_forward

    stack = _frame_stack("lstm", 2)
    groups = [[0, 1, 5, 6], [2, 3, 4]]
    frames = FrameFlow(stack, groups) if fast else StackFrames(stack, groups)
    x, cond = (torch.randn(3, 6, d, generator=torch.Generator().manual_seed(5)) for d in (5, FRAME_COND))
    with cached_weights(stack):
        y, logdet, _ = stack(x, cond)
        got, got_logdet = sequence_forward(frames, x, [cond[..., g] for g in groups])
        torch.testing.assert_close(got, y, atol=1e-5, rtol=0)
        torch.testing.assert_close(got_logdet, logdet, atol=1e-5, rtol=0)
        control = frames.project(cond[:, 0, groups[1]], 1, frames.project(cond[:, 0, groups[0]], 0))
        back, back_logdet, _ = frames.reverse(y[:, 0], control, frames.begin(3))
        torch.testing.assert_close(back, x[:, 0], atol=1e-5, rtol=0)
        torch.testing.assert_close(back_logdet, -logdet[:, 0], atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="exactly once"):
        StackFrames(stack, [[0, 1], [2, 3]])


def test_frame_flow_projects_blocks_of_frames_and_broadcasts_over_the_batch():
    stack = _frame_stack("lstm", 2)
    fast = FrameFlow(stack, [[0, 1, 2], [3, 4, 5, 6]])
    cond = torch.randn(4, FRAME_COND, generator=torch.Generator().manual_seed(1))
    block = fast.project(cond[:, 3:], 1)  # four frames' share of group 1 in one product
    assert block.shape == (4, 3, 32)  # K = 3 steps, G = 4H = 32
    torch.testing.assert_close(block[2], fast.project(cond[2:3, 3:], 1)[0], atol=1e-6, rtol=0)
    y = torch.randn(2, 5, generator=torch.Generator().manual_seed(2))
    shared = fast.project(cond[:1, :3], 0) + block[:1]  # (1, K, G): the same control for both rows
    x, _, _ = fast.reverse(y, shared, fast.begin(2))
    expected = stack.reverse(y[:, None], cond[:1, None].expand(2, -1, -1))[0][:, 0]
    torch.testing.assert_close(x, expected, atol=1e-5, rtol=0)


def test_frame_flow_without_control_and_in_float64():
    stack = FlowStack(4, 0, 2, "gru", hidden=6, layers=2, generator=0)
    stack = perturb(stack, scale=0.2).double()
    fast = FrameFlow(stack)
    y = torch.randn(2, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    x, logdet, _ = fast.reverse(y, None)  # no control, state None: a fresh start
    expected, expected_logdet, _ = stack.reverse(y[:, None])
    assert x.dtype == torch.float64
    torch.testing.assert_close(x, expected[:, 0], atol=1e-12, rtol=0)
    torch.testing.assert_close(logdet, expected_logdet[:, 0], atol=1e-12, rtol=0)


@pytest.mark.parametrize("kind", list(CONDITIONERS))
def test_frame_flow_int8_stays_close(kind):
    stack = _frame_stack(kind, 2)
    y, cond = (torch.randn(4, d, generator=torch.Generator().manual_seed(3)) for d in (5, FRAME_COND))
    exact, _, _ = stack.reverse(y[:, None], cond[:, None])
    int8 = FrameFlow(stack, quantize=True)
    x, _, _ = int8.reverse(y, int8.project(cond), int8.begin(4))
    assert (x - exact[:, 0]).abs().max() < 0.05 * exact.abs().max()
    assert not torch.equal(x, exact[:, 0])


@pytest.mark.parametrize("kind", list(CONDITIONERS))
@pytest.mark.parametrize("quantize", [False, True])
def test_frame_flow_scripts_its_loop_and_python_runs_the_same_code(kind, quantize, monkeypatch):
    import warnings

    from moglow.flows import inference

    stack = _frame_stack(kind, 2)
    y, cond = (torch.randn(3, d, generator=torch.Generator().manual_seed(5)) for d in (5, FRAME_COND))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a failed script would warn and fall back to Python
        scripted = FrameFlow(stack, quantize=quantize)
    assert isinstance(scripted.loop, torch.jit.ScriptModule)
    monkeypatch.setattr(inference, "frame_loop", lambda loop: loop)  # as where torch cannot script it
    python = FrameFlow(stack, quantize=quantize)
    assert not isinstance(python.loop, torch.jit.ScriptModule)
    state_s, state_p = scripted.begin(3), python.begin(3)
    for t in range(3):  # the state carried over frames
        x_s, logdet_s, state_s = scripted.reverse(y + t, scripted.project(cond), state_s)
        x_p, logdet_p, state_p = python.reverse(y + t, python.project(cond), state_p)
        torch.testing.assert_close(x_s, x_p, atol=1e-5, rtol=0)
        torch.testing.assert_close(logdet_s, logdet_p, atol=1e-5, rtol=0)
    y_s, logdet_s, _ = scripted(y, scripted.project(cond), state_s)
    y_p, logdet_p, _ = python(y, python.project(cond), state_p)
    torch.testing.assert_close(y_s, y_p, atol=1e-5, rtol=0)
    torch.testing.assert_close(logdet_s, logdet_p, atol=1e-5, rtol=0)


def test_frame_flow_refuses_what_it_cannot_compute():
    stack = _frame_stack("lstm", 1)
    with pytest.raises(ValueError, match="exactly once"):
        FrameFlow(stack, [[0, 1, 2], [2, 3, 4, 5, 6]])

    class Custom(nn.Module):
        def forward(self, inputs, state=None):
            return torch.zeros(*inputs.shape[:-1], 6), state

    custom = FlowStack(5, FRAME_COND, 2, "mlp", hidden=8, generator=0)
    for step in custom.steps:
        step.coupling.conditioner = Custom()
    with pytest.raises(TypeError, match="Custom.*FlowStack.reverse"):
        FrameFlow(custom)
