"""The small-corpus recipe's premise, on the real demo corpus: a MoGlow with linear dynamics
samples motion whose hand speed, acceleration and jerk are near the held-out truth's before any
flow training, while the paper's MoGlow at the same start jitters (docs/motion-quality.md)."""

import numpy as np
import pytest
import torch

from moglow.data.corpus import Corpus
from moglow.data.prepare import prepare_corpus
from moglow.evaluation import kinematic_ratios, kinematic_stats
from moglow.model.config import MoGlowConfig
from moglow.model.moglow import MoGlow
from moglow.synthesis.rollout import sample

SPLIT = "val=003_Neutral_2_x_1_0:70-90,test=003_Neutral_2_x_1_0:90-130"


@pytest.fixture(scope="module")
def corpus(data_dir, tmp_path_factory):
    return Corpus.load(
        prepare_corpus(data_dir / "zeggs-9j", tmp_path_factory.mktemp("mq") / "corpus", split=SPLIT, progress=False)
    )


def _initialised(corpus: Corpus, linear_dynamics: bool) -> MoGlow:
    """An untrained cpu-small-sized MG-H, initialised from the training split as `train` does."""
    dims = corpus.dims()
    height = [corpus.style_names.index("height")]
    config = MoGlowConfig(
        motion_dim=dims["motion"],
        speech_dim=dims["speech"],
        style_dim=1,
        num_steps=8,
        hidden=64,
        conditioner_layers=1,
        linear_dynamics=linear_dynamics,
    )
    model = MoGlow(config, generator=0)
    norm = corpus.manifest["normalisation"]
    model.set_normalisation(
        norm["speech"]["mean"],
        norm["speech"]["std"],
        np.asarray(norm["style"]["mean"])[height],
        np.asarray(norm["style"]["std"])[height],
    )
    train = [corpus.window(s, 0, s.length) for s in corpus.segments("train")]
    model.fit_dynamics(
        (torch.from_numpy(a["motion"]), torch.from_numpy(a["speech"]), torch.from_numpy(a["style"][:, height]))
        for a in train
    )
    windows = [{k: torch.from_numpy(v[i : i + 95]) for k, v in a.items()} for a in train for i in range(0, 1300, 250)]
    model.data_init(
        torch.stack([w["motion"] for w in windows]),
        torch.stack([w["speech"] for w in windows]),
        torch.stack([w["style"][:, height] for w in windows]),
    )
    return model.eval()


@pytest.mark.slow
@pytest.mark.parametrize("linear_dynamics", [True, False])
def test_untrained_linear_dynamics_move_like_the_truth(corpus, linear_dynamics):
    torch.set_num_threads(1)
    model = _initialised(corpus, linear_dynamics)
    test = corpus.window(corpus.segments("test")[0], 0, 400)  # 20 s of held-out speech and its style curve
    height = [corpus.style_names.index("height")]
    start = torch.from_numpy(corpus.pipeline.transform(corpus.pipeline.mean_pose())[0])
    features = sample(
        model, torch.from_numpy(test["speech"]), torch.from_numpy(test["style"][:, height]), start, [0, 1]
    )
    generated = [corpus.pipeline.inverse(f.numpy()) for f in features]
    truth = [corpus.pipeline.inverse(test["motion"])]
    ratios = kinematic_ratios(kinematic_stats(generated), kinematic_stats(truth))["hip-centric"]
    values = [ratios[group][k] for group in ("hands", "arms") for k in ("speed", "acceleration", "jerk")]
    if linear_dynamics:
        assert all(0.67 <= r <= 1.5 for r in values), ratios
    else:  # the paper's flow before training samples each frame nearly independently: it jitters
        assert ratios["hands"]["jerk"] > 5, ratios
