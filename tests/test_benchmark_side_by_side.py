"""benchmarks/reference_side_by_side.py against a stand-in for the authors' checkout.

The stand-in `glow` package is written here (a trivial conditional affine model with the call
signature the script uses: `Glow(x_channels, cond_channels, hparams)`, `init_lstm_hidden`,
`forward(x, cond)` -> (z, nll), `forward(z=None, cond=..., eps_std=..., reverse=True)`,
`loss_generative`, `set_actnorm_init`; `JsonConfig`): none of the authors' code. It checks
the shapes the script gives it, so a wrong cond width or layout fails the run.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "reference_side_by_side.py"

MODELS = """
import torch
from torch import nn


class Glow(nn.Module):
    def __init__(self, x_channels, cond_channels, hparams):
        super().__init__()
        self.channels, self.cond_channels = x_channels, cond_channels
        self.z_shape = [hparams.Train.batch_size, x_channels, 1]
        self.net = nn.Linear(cond_channels, 2 * x_channels)
        self.hidden_ready = False

    def init_lstm_hidden(self):
        self.hidden_ready = True

    def set_actnorm_init(self, inited=True):
        pass

    def forward(self, x=None, cond=None, z=None, eps_std=None, reverse=False):
        assert self.hidden_ready and cond.shape[1] == self.cond_channels, cond.shape
        shift, log_scale = torch.tanh(self.net(cond.transpose(1, 2)).transpose(1, 2)).chunk(2, dim=1)
        if reverse:
            assert cond.shape == (self.z_shape[0], self.cond_channels, 1), cond.shape
            with torch.no_grad():
                z = torch.randn(self.z_shape) * eps_std if z is None else z
                return (z - shift) * torch.exp(-log_scale)
        assert x.shape == (cond.shape[0], self.channels, cond.shape[2]), (x.shape, cond.shape)
        z = x * torch.exp(log_scale) + shift
        return z, (0.5 * z**2 - log_scale).sum(dim=(1, 2)) / x.shape[2]

    @staticmethod
    def loss_generative(nll):
        return nll.mean()
"""

CONFIG = """
import json


class JsonConfig(dict):
    def __init__(self, arg):
        if isinstance(arg, str):
            with open(arg) as f:
                arg = json.load(f)
        super().__init__({k: JsonConfig(v) if isinstance(v, dict) else v for k, v in arg.items()})

    __getattr__ = dict.__getitem__

    def to_dict(self):
        return {k: v.to_dict() if isinstance(v, JsonConfig) else v for k, v in self.items()}
"""

HPARAMS = {
    "Glow": {"hidden_channels": 16, "K": 2, "num_layers": 2},
    "Optim": {"name": "adam", "args": {"lr": 0.0015, "betas": [0.9, 0.999], "eps": 1e-8}},
    "Device": {"glow": ["cuda:0"], "data": "cuda:0"},
    "Train": {"batch_size": 80, "max_grad_clip": 5, "max_grad_norm": 100},
}


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=120)


@pytest.mark.slow  # five Python processes: about 20 s
def test_side_by_side_tables_with_a_stand_in_reference(data_dir, tmp_path):
    reference = tmp_path / "StyleGestures"
    (reference / "glow").mkdir(parents=True)
    (reference / "glow" / "models.py").write_text(MODELS)
    (reference / "glow" / "config.py").write_text(CONFIG)
    (reference / "hparams" / "preferred").mkdir(parents=True)
    (reference / "hparams" / "preferred" / "style_gestures.json").write_text(json.dumps(HPARAMS))

    done = _run(
        "--reference", reference, "--preset", "tiny", "--batch", 4, "--window", 16,
        "--steps", 1, "--warmup", 1, "--frames", 2, "--threads", 1,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    out = done.stdout
    assert "- CPU: " in out and "flags: " in out and "Threads: 1; torch " in out
    # the tiny preset: 2 x 45 past poses + (2 + 2 + 1) x 27 speech channels; sampling adds a style channel
    assert "225 control channels" in out and "control of 226 channels" in out
    rows = [line for line in out.splitlines() if line.startswith("| 1 |")]
    assert rows[0].startswith("| 1 | authors' | 32-true | 4 (4) x 16 |") and "| **1.00x** |" in rows[0]
    assert any(r.startswith("| 1 | moglow | 32-true | 4 (4) x 16 |") and "x** |" in r for r in rows)
    sampling = [
        r for r in rows if r.startswith(("| 1 | authors' | float32", "| 1 | moglow | float32", "| 1 | moglow | int8"))
    ]
    assert len(sampling) == 3 and sampling[0].count("1.00x") == 2
    for row in sampling[1:]:
        speedups = row.split("| **")[1].split("** |")[0].split(", ")
        assert all(float(s.rstrip("x")) > 0 for s in speedups)
    assert not list(reference.rglob("__pycache__"))  # nothing written into the checkout


def test_a_folder_without_glow_models_is_a_clear_error(tmp_path):
    done = _run("--reference", tmp_path / "nowhere")
    assert done.returncode == 2
    assert "glow/models.py" in done.stderr and str(tmp_path / "nowhere") in done.stderr
    assert "Traceback" not in done.stderr
