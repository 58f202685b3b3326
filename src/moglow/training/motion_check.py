"""Free-running validation: does the checkpoint's sampled motion move like the validation truth
and obey the style? The likelihood is teacher-forced (true past poses) and cannot see either;
`--set select_by=motion` picks best.pt by this check as well (docs/motion-quality.md, "Selection by motion").

At each validation the model samples the validation speech through the one rollout (seeded, so
steps compare), at the 15, 50 and 85 % level of each of its style channels (once without style),
the speech repeated back to back until the samples are at least `seconds` long: a model can
move well for 20 s and drift after 30, and users sample minutes. For each pass over the speech
the hands' and forearms' hip-centric mean speed, acceleration and jerk are compared with the
truth's (the worst pass counts), and the 4 s style signal the samples realise (pooled over the
passes) with the requested levels: its medians (ordered like the requests?) and inter-quartile
ranges (each narrower than the gaps to the neighbouring requests? the paper's Figure 4
criterion, `style_accuracy.channel_accuracy`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from moglow.synthesis.rollout import sample, start_pose

LEVELS = ("15", "50", "85")  # percentiles of the style requests
SCALES = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2)  # the prior scales `MotionCheck.calibrate` tries
RATIO_LIMIT = 1.5  # kinematic ratios within [1 / limit, limit] (0.67-1.5x) pass
QUANTITIES = ("speed", "acceleration", "jerk")


@dataclass(frozen=True)
class Validation:
    """One validation's figures: NLL per frame (nats), the worst kinematic ratio (max of r and 1/r
    over hands and arms, speed, acceleration, jerk; 1 is the truth's), whether every style
    channel's realised medians are ordered like the requests and whether the IQRs of the checked
    channels are narrower than the gaps between the requests (both True without style)."""

    nll: float
    worst_ratio: float
    ordered: bool
    iqr_narrower: bool = True  # a best.pt saved before the criterion: counted as meeting it

    @property
    def passes(self) -> bool:
        """Whether the sampled motion passes: ratios within RATIO_LIMIT, style medians ordered."""
        return self.worst_ratio <= RATIO_LIMIT and self.ordered

    def figures(self) -> dict:
        """{worst_ratio, ordered, iqr_narrower}: what `Validation(nll, **figures)` rebuilds."""
        return {"worst_ratio": self.worst_ratio, "ordered": self.ordered, "iqr_narrower": self.iqr_narrower}

    @property
    def grade(self) -> int:
        """0: fails; 1: passes; 2: passes with the checked channels' IQRs narrower than the gaps."""
        return 0 if not self.passes else 1 + self.iqr_narrower

    def better_than(self, other: Validation | None) -> bool:
        """Selection by motion: the higher grade wins (a passing validation beats a failing one,
        and one whose style IQRs are narrow beats one whose are not); between two of one passing
        grade, the lower NLL; between two that fail, the smaller worst ratio (ordered first)."""
        if other is None:
            return True
        if self.grade != other.grade:
            return self.grade > other.grade
        if self.passes:
            return self.nll < other.nll
        return (not self.ordered, self.worst_ratio) < (not other.ordered, other.worst_ratio)


class MotionCheck:
    """Samples of the validation speech (T, Da) raw, scored against its truth (T, Dm)
    standardised features; style_levels: {channel: [raw value at 15, 50, 85 %]} of the model's
    style channels in its order (empty: speech only); seeds: one sample per seed and level (the
    IQRs of one 20 s sample are noisy: more seeds steady them at the cost of a larger batch);
    iqr_channels: the channels whose IQRs `Validation.iqr_narrower` judges (the others: order
    only); seconds: the speech is repeated until the samples are at least this long (0: once)."""

    def __init__(
        self,
        pipeline,
        speech: np.ndarray,
        truth: np.ndarray,
        style_levels: dict,
        seeds=(0,),
        iqr_channels=(),
        seconds: float = 0.0,
    ):
        from moglow.evaluation.kinematics import kinematic_stats  # here: moglow.evaluation imports training

        self.pipeline = pipeline
        self.fps = float(pipeline.config.fps)
        self.pass_frames = len(speech)
        self.passes = max(1, math.ceil(seconds * self.fps / self.pass_frames))
        self.speech = torch.from_numpy(np.tile(np.asarray(speech, dtype=np.float32), (self.passes, 1)))
        self.truth_stats = kinematic_stats([pipeline.inverse(np.asarray(truth, dtype=np.float32))], self.fps)
        self.style_levels = {name: [float(v) for v in values] for name, values in style_levels.items()}
        self.seeds = [int(s) for s in seeds]
        self.iqr_channels = set(iqr_channels)

    def requests(self) -> list[tuple[str | None, int, np.ndarray]]:
        """(channel or None, level index, raw style (S,)) of each sampled condition: each channel at
        each level, the others at their 50 % value."""
        names = list(self.style_levels)
        if not names:
            return [(None, 0, np.zeros(0, dtype=np.float32))]
        middle = np.array([self.style_levels[n][1] for n in names], dtype=np.float32)
        out = []
        for k, name in enumerate(names):
            for level, value in enumerate(self.style_levels[name]):
                style = middle.copy()
                style[k] = value
                out.append((name, level, style))
        return out

    @torch.no_grad()
    def score(self, model, nll: float) -> Validation:
        """The Validation of `model` (a MoGlow, in eval mode) whose validation NLL is `nll`."""
        from moglow.evaluation.kinematics import kinematic_stats
        from moglow.evaluation.style_accuracy import channel_accuracy, level_stats, realised_style

        requests = self.requests()
        styles = np.repeat(np.stack([style for _, _, style in requests]), len(self.seeds), axis=0)  # (R n, S)
        curve = torch.from_numpy(styles).expand(len(self.speech), -1, -1)  # every request in one batch
        start = torch.from_numpy(start_pose(self.pipeline)).to(self.speech)
        seeds = self.seeds * len(requests)
        features = sample(model, self.speech, curve, start, seeds, frames=model.frame_flow()).numpy()
        passes, realised, n = [[] for _ in range(self.passes)], {}, len(self.seeds)
        cuts = [slice(k * self.pass_frames, (k + 1) * self.pass_frames) for k in range(self.passes)]
        for r, (name, level, _) in enumerate(requests):
            takes = [[self.pipeline.inverse(f[cut]) for f in features[r * n : (r + 1) * n]] for cut in cuts]
            for motions, pass_takes in zip(passes, takes):
                motions += pass_takes
            if name is not None:
                values = np.concatenate([realised_style(m, [name], self.fps)[:, 0] for t in takes for m in t])
                realised.setdefault(name, {})[LEVELS[level]] = level_stats(values, self.style_levels[name][level])
        worst = max(self._worst_ratio(kinematic_stats(motions, self.fps)) for motions in passes)
        accuracy = {name: channel_accuracy(levels) for name, levels in realised.items()}
        ordered = all(a["ordered"] for a in accuracy.values())
        narrow = all(a["iqr_narrower"] for name, a in accuracy.items() if name in self.iqr_channels)
        return Validation(float(nll), float(worst), ordered, narrow)

    @torch.no_grad()
    def calibrate(self, model, scales=SCALES) -> tuple[float, dict[float, float]]:
        """The prior scale at which `model`'s free-running samples (every style channel at 50 %)
        move like the validation truth, and {scale: ratio} of the scales tried (increasing). The
        ratio: the geometric mean of the hands' and arms' speed, acceleration and jerk ratios
        over all passes (a non-finite one counts as too fast); the scale: where it crosses 1
        (linear between the first two scales that straddle 1; the nearest end when none do).
        Scales are absolute: model.sampling_scale does not enter."""
        from moglow.evaluation.kinematics import kinematic_ratios, kinematic_stats

        style = np.array([levels[1] for levels in self.style_levels.values()], dtype=np.float32)
        n, scales = len(self.seeds), [float(s) for s in scales]
        curve = torch.from_numpy(style).expand(len(self.speech), n * len(scales), -1)
        start = torch.from_numpy(start_pose(self.pipeline)).to(self.speech)
        temperatures = [s / model.sampling_scale for s in scales for _ in range(n)]
        features = sample(model, self.speech, curve, start, self.seeds * len(scales), None, temperatures).numpy()
        ratios = {}
        for k, scale in enumerate(scales):
            motions = [self.pipeline.inverse(f) for f in features[k * n : (k + 1) * n]]
            r = kinematic_ratios(kinematic_stats(motions, self.fps), self.truth_stats)["hip-centric"]
            ratios[scale] = float(
                np.exp(np.mean([np.log(max(r[g][q], 1e-12)) for g in ("hands", "arms") for q in QUANTITIES]))
            )
        logs = np.nan_to_num(np.log([ratios[s] for s in scales]), nan=np.inf)
        for k in range(len(scales) - 1):
            if logs[k] <= 0 < logs[k + 1]:
                return float(scales[k] + (scales[k + 1] - scales[k]) * -logs[k] / (logs[k + 1] - logs[k])), ratios
        return (scales[0] if logs[0] > 0 else scales[-1]), ratios

    def _worst_ratio(self, stats: dict) -> float:
        """max(r, 1 / r) over the hands' and arms' hip-centric kinematic ratios r of `stats`
        (`kinematic_stats`) to the truth's (inf where one is 0)."""
        from moglow.evaluation.kinematics import kinematic_ratios

        ratios = kinematic_ratios(stats, self.truth_stats)["hip-centric"]
        values = [ratios[g][q] for g in ("hands", "arms") for q in QUANTITIES]
        return max(max(r, 1.0 / r) if r > 0 else float("inf") for r in values)
