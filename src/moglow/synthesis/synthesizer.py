"""Synthesizer: a checkpoint loaded once; speech (+ style, + root path) -> sampled motions.

    from moglow.synthesis import Synthesizer
    s = Synthesizer("run/best.pt")
    motions = s.synthesize("speech.wav", samples=3, seed=1, style={"height": "85%"})

Speech features are computed with the checkpoint's SpeechFeatureConfig, exactly as in
training. Every sample starts from the corpus mean pose; the N samples of a call are one batch,
sampled frame by frame (see `rollout.py`), sample i with noise from a torch.Generator seeded
with seed + i: a seed gives the same motions, the samples of a batch differ, and sample i of
a batch is the motion that `samples=1, seed=seed + i` gives (up to float rounding).

A baseline checkpoint (`moglow train --model lstm|cvae|arp`) predicts the whole sequence at
once (`_baseline_poses`), post-processed as its config says; it takes no style and no root
path, and does not stream.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import moglow
from moglow.audio import as_mono_float, load_wav, recording_level, speech_features
from moglow.errors import AudioError, ConfigError
from moglow.formats.layout import sample_name
from moglow.limits import frame_rate
from moglow.motion.resample import resample
from moglow.motion.skeleton import Motion
from moglow.synthesis.checkpoint import Checkpoint, load_checkpoint
from moglow.synthesis.long_speech import (
    check_request,
    file_level,
    frame_count,
    progress_bar,
    speech_blocks,
    streamable,
)
from moglow.synthesis.output import check_formats, write_outputs
from moglow.synthesis.request import Request
from moglow.synthesis.rollout import Rollout, start_pose
from moglow.synthesis.root_path import RootPath, read_root_path
from moglow.synthesis.style import StylePlan, StyleValue

Speech = str | Path | np.ndarray | tuple[np.ndarray, int]
Progress = Callable[[float], None]


@dataclass(eq=False)
class Generation:
    """The sampled features of one call: motion (N, T, Dm) standardised, speech (T, Da) raw,
    style (T, S) in signal units, the given root path (FB-C) or None, the speech's duration in
    seconds, the loudness shift its speech was matched with (`MoGlow.match_level`), and the
    speaking level its relative-level features were taken against (None: absolute levels or
    features given)."""

    motion: np.ndarray
    speech: np.ndarray
    style: np.ndarray
    root: RootPath | None
    seconds: float
    level_shift: float = 0.0
    speech_level: float | None = None


class Synthesizer:
    """Samples gestures from a checkpoint (a path or a loaded `Checkpoint`).

    device: torch device of the model (ConfigError if this torch cannot use it); threads:
    torch CPU threads (None or 0: torch's default; it is process-wide); quantize: int8 dynamic
    quantisation of the conditioners' matrix products (CPU only; see
    `moglow.flows.inference`)."""

    def __init__(
        self,
        checkpoint: str | Path | Checkpoint,
        device: str | torch.device = "cpu",
        threads: int | None = None,
        quantize: bool = False,
    ):
        self.device = _torch_device(device)
        if threads is not None and (not isinstance(threads, numbers.Integral) or threads < 0):
            raise ConfigError(f"threads={threads!r}: give a whole number of CPU threads, or 0 for torch's default")
        if threads:
            torch.set_num_threads(int(threads))
        self.checkpoint = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
        self.source = "<Checkpoint>" if isinstance(checkpoint, Checkpoint) else str(checkpoint)
        if quantize and self.device.type != "cpu":
            raise ConfigError(f"quantize=True runs on the CPU only; use device='cpu' (got {self.device})")
        self.quantize = quantize
        self.model = self.checkpoint.model.eval().to(self.device)
        self.baseline = self.checkpoint.kind != "moglow"
        if self.baseline and quantize:
            raise ConfigError(
                f"`quantize=True`: the checkpoint {self.source} is the {self.checkpoint.kind} baseline, "
                "which has no quantised sampler; omit `quantize`"
            )
        self.frames = None if self.baseline else self.model.frame_flow("int8" if quantize else "fast")
        self.pipeline = self.checkpoint.pipeline
        self.speech_config = self.checkpoint.speech_config
        self.fps = float(self.pipeline.config.fps)
        style = self.checkpoint.style
        self.style_names = list(style.get("names", []))
        self.percentiles = dict(style.get("percentiles", {}))
        self.initial_pose = torch.from_numpy(start_pose(self.pipeline)).to(self.device)
        self.full_body = self.pipeline.config.root == "deltas"
        self.given_root = self.model.config.given_dim > 0  # FB-C: the root is an input
        roots = self.pipeline.num_root_features
        self._root_mean = self.pipeline.feature_mean[:roots].astype(np.float32)
        self._root_std = self.pipeline.feature_std[:roots].astype(np.float32)

    @property
    def lookahead_seconds(self) -> float:
        """The model's speech lookahead r / fps."""
        return self.model.config.lookahead / self.fps

    # -- inputs -----------------------------------------------------------------------------
    def speech_features(self, speech: Speech, level: float | None = None) -> tuple[np.ndarray, float]:
        """Raw speech features (T, Da) of a WAV path, of float samples (N,) or (N, channels)
        in [-1, 1] at the checkpoint's sample rate, or of a (samples, sample_rate) pair,
        T = round(duration * fps); and the duration in seconds. Channels are averaged as
        `load_wav` does; integer samples are refused (AudioError), not scaled. level: the
        speaking level of relative-level features (default: the recording's, `speech_level`)."""
        samples, rate, source = self._samples(speech)
        features = speech_features(samples, rate, self.speech_config, source=source, level=level)
        return features, len(samples) / rate

    def speech_level(self, speech: Speech) -> float | None:
        """The speaking level (log-mel nats) of a whole recording, against which a relative-level
        checkpoint's features are taken (`SpeechFeatureConfig.level_range`); None for absolute
        levels. A stream given it (`stream(speech_level=...)`) equals offline synthesis."""
        if not self.speech_config.relative:
            return None
        if streamable(speech, self.speech_config):
            return file_level(speech, self.speech_config)
        samples, rate, _ = self._samples(speech)
        return recording_level(samples, rate, self.speech_config)

    def _samples(self, speech: Speech) -> tuple[np.ndarray, int, str]:
        """(mono float samples (N,), sample rate, name) of `speech` (see `speech_features`)."""
        source = "audio samples"
        if isinstance(speech, (str, Path)):
            samples, rate = load_wav(speech)
            source = str(speech)
        elif isinstance(speech, tuple):
            samples, rate = as_mono_float(speech[0], source), int(speech[1])
        else:
            samples, rate = as_mono_float(speech, source), self.speech_config.sample_rate
        if rate < 1:
            raise AudioError(f"{source}: sample rate {rate} Hz; give the audio's rate in Hz (e.g. 16000)")
        self.check_duration(len(samples), rate, source)
        if not np.isfinite(samples).all():
            raise AudioError(f"{source}: holds NaN or infinite samples; give finite audio in [-1, 1]")
        return samples, rate, source

    def check_duration(self, num_samples: int, sample_rate: int, source: str) -> None:
        """AudioError unless the audio lasts at least one motion frame."""
        seconds, minimum = num_samples / sample_rate, 1.0 / self.fps
        if seconds < minimum:
            raise AudioError(
                f"{source}: {seconds:.3f} s of audio is too short; synthesis needs at least {minimum:.3f} s "
                f"(one frame at {self.fps:g} fps): give a longer recording"
            )

    def style_plan(self, style: Mapping[str, StyleValue] | StylePlan | None) -> StylePlan:
        """The checked style request (see `style.py`); a StylePlan (e.g. a live one that
        changes while it streams) is used as it is."""
        if isinstance(style, StylePlan):
            return style
        return StylePlan(style, self.style_names, self.percentiles, self.fps)

    def root_path(self, root: str | Path | RootPath | None) -> RootPath | None:
        """The given root path (FB-C) from a CSV or BVH file, or None (FB-U, upper body)."""
        if root is None:
            if self.given_root:
                raise ConfigError(
                    f"the checkpoint {self.source} follows a given root path (FB-C): give one as `root`, a CSV of "
                    "time,x,z,heading rows or a reference BVH",
                    field="root",
                )
            return None
        if not self.full_body:
            raise ConfigError(
                f"`root={root}`: the checkpoint {self.source} is an upper-body (hip-centric) model without root motion; "
                "a given root path needs a model trained on a full-body corpus",
                field="root",
            )
        if not self.given_root:
            raise ConfigError(
                f"`root={root}`: the checkpoint {self.source} generates its own root motion (FB-U) and cannot follow "
                "a path; train a model that takes the root as an input (`root_control=True`), or give no root path",
                field="root",
            )
        if isinstance(root, RootPath):
            if abs(root.fps - self.fps) > 1e-9 * self.fps:
                raise ConfigError(
                    f"root path {root.source}: at {root.fps:g} fps; give it at the model's {self.fps:g} fps "
                    "(or as a CSV or BVH file, which are resampled)"
                )
            return root
        if not isinstance(root, (str, Path)):
            raise ConfigError(f"`root={type(root).__name__}`: give a CSV or BVH path, or a RootPath")
        return read_root_path(root, self.pipeline)

    def root_features(self, path: RootPath):
        """A `Rollout` given source: the path's standardised root features of frames [start, stop)."""
        features = torch.from_numpy((path.deltas() - self._root_mean) / self._root_std).float().to(self.device)

        def frames(start: int, stop: int) -> torch.Tensor:
            path.check_covers(stop)
            return features[start:stop]

        return frames

    def level_shift(self, speech: Speech) -> float:
        """The loudness shift that brings a whole recording (as in `speech_features`) to the
        training speech's level (`MoGlow.match_level`; 0 for a model whose dynamics do not read
        the speech, or whose features are relative to each recording's level). Offline synthesis
        applies it by itself; a stream, whose level is not known until it ends, takes it as an
        argument."""
        if not self._shifts_level:
            return 0.0
        return self.model.match_level(torch.from_numpy(np.concatenate(list(self.speech_blocks(speech)[2]))))[1]

    def rollout(self, request: Request, plan: StylePlan, root: RootPath | None) -> Rollout:
        """A frame loop for the request's samples (`Request`), its style planned and root read."""

        def style(start: int, stop: int) -> torch.Tensor:
            return torch.from_numpy(plan.frames(start, stop)).to(self.device)

        given = None if root is None else self.root_features(root)
        generators = request.generators()
        return Rollout(self.model, self.frames, self.initial_pose, generators, style, given, request.temperature)

    # -- offline ----------------------------------------------------------------------------
    def generate(self, speech: Speech, *, progress: Progress | None = None, **request) -> Generation:
        """Sample feature sequences for the whole speech (see `Generation`); request: the fields
        of `Request` (samples, seed, temperature, style, root); progress(fraction) is called
        after each second of speech when given."""
        level = self.speech_level(speech)
        frames, seconds, blocks = self.speech_blocks(speech, level)
        return self._generate(frames, seconds, blocks, Request.of(request), progress, level)

    def generate_from_features(
        self, features: np.ndarray, seconds: float, *, progress: Progress | None = None, **request
    ) -> Generation:
        """`generate` for raw speech features (T, Da) already computed with the checkpoint's
        SpeechFeatureConfig (e.g. a prepared corpus's), lasting `seconds`."""
        return self._generate(len(features), seconds, iter([features]), Request.of(request), progress)

    def _generate(
        self,
        frames: int,
        seconds: float,
        blocks: Iterator[np.ndarray],
        request: Request,
        progress,
        speech_level: float | None = None,
    ) -> Generation:
        """`generate` of speech features given as blocks (k, Da) totalling `frames` (taken
        against `speech_level`, recorded in the Generation)."""
        plan, path = self.style_plan(request.style), self.root_path(request.root)
        plan.check_arrays(frames)
        style_values = plan.frames(0, frames)
        if path is not None:
            path.check_covers(frames)
        check_request(request.samples, frames, self._bytes_per_frame)
        if self.baseline:
            features = np.concatenate(list(blocks))
            poses = self._baseline_poses(features, request)
            return Generation(poses, features, style_values, path, seconds, speech_level=speech_level)
        level_shift = 0.0
        if self._shifts_level:  # the whole speech's level sets the shift
            blocks = list(blocks)
            level_shift = self.model.match_level(torch.from_numpy(np.concatenate(blocks)))[1]
        rollout = self.rollout(request, plan, path)
        piece = max(1, round(self.fps)) if progress else None  # frames between progress calls
        features, poses = [], []
        with progress_bar(frames, seconds, request.samples) as bar:
            for block in blocks:
                features.append(block)
                step = piece or max(1, len(block))
                for start in range(0, len(block), step):
                    chunk = torch.from_numpy(block[start : start + step]).to(self.device)
                    poses.append(rollout.push(self.model.match_level(chunk, level_shift)[0]))
                    bar.update(len(poses[-1]))
                    if progress:
                        progress(rollout.frames_done / frames)
            poses.append(rollout.flush())
            bar.update(len(poses[-1]))
        poses = torch.cat(poses)
        motion = poses.transpose(0, 1).cpu().numpy()
        return Generation(motion, np.concatenate(features), style_values, path, seconds, level_shift, speech_level)

    @property
    def _shifts_level(self) -> bool:
        """Whether the model's dynamics read absolute speech levels, matched by a shift."""
        return not self.baseline and self.model.matches_level

    def speech_blocks(self, speech: Speech, level: float | None = None) -> tuple[int, float, Iterator[np.ndarray]]:
        """(frames T, seconds, feature blocks (k, Da) totalling T frames): a long speech file
        read and featurised block by block (`long_speech`), anything else in one block;
        level: as `speech_features`."""
        if not streamable(speech, self.speech_config):
            features, seconds = self.speech_features(speech, level)
            return len(features), seconds, iter([features])
        rate, num_samples, blocks = speech_blocks(speech, self.speech_config, level)
        self.check_duration(num_samples, rate, str(speech))
        return frame_count(num_samples, rate, self.fps), num_samples / rate, blocks

    @property
    def _bytes_per_frame(self) -> int:
        """Memory of one output frame of one sample, roughly: its features, its Motion on the
        full skeleton (float64 quaternions and translations) and its BVH text."""
        joints = self.pipeline.skeleton.num_joints
        return 4 * self.model.config.motion_dim + joints * 7 * 8 + joints * 6 * 12

    @torch.inference_mode()
    def _baseline_poses(self, features: np.ndarray, request: Request) -> np.ndarray:
        """A baseline's motion features (N, T, Dm) for raw speech features (T, Da): sample i
        with its latent (cvae) drawn from a generator seeded with seed + i."""
        speech = torch.from_numpy(features)[None].to(self.device)
        poses = [
            self.model.sample(speech, generator=generator, temperature=request.temperature)[0]
            for generator in request.generators(self.device)
        ]
        return torch.stack(poses).cpu().numpy()

    def motions(self, generation: Generation, fps: float | None = None) -> list[Motion]:
        """Motions on the full original skeleton, at the model rate or at `fps`."""
        fps = None if fps is None else frame_rate(fps)
        frames = generation.motion.shape[1]
        trajectory = None if generation.root is None else generation.root.trajectory(frames)
        motions = [self.pipeline.inverse(f, root_trajectory=trajectory) for f in generation.motion]
        return [self.at_fps(m, fps, generation.seconds) for m in motions]

    def at_fps(self, motion: Motion, fps: float | None, seconds: float) -> Motion:
        """`motion` (at the model rate) resampled to `fps` with round(seconds * fps) frames:
        frames past the last model frame's time (less than one model frame) hold its pose."""
        if fps is None or abs(fps - self.fps) <= 1e-9 * fps:
            return motion
        resampled = resample(motion, fps)
        frames = math.floor(seconds * fps + 0.5)
        if resampled.num_frames >= frames:
            return resampled.slice(0, frames)
        hold = np.arange(frames).clip(max=resampled.num_frames - 1)
        return Motion(resampled.skeleton, fps, resampled.rotations[hold], resampled.positions[hold])

    def synthesize(self, speech: Speech, *, fps: float | None = None, **request) -> list[Motion]:
        """Motions for the speech. speech: a WAV path, samples at the checkpoint's rate or
        (samples, sample_rate); request: the fields of `Request` (samples, seed, temperature,
        style, root; an FB-C model sees the root r frames ahead and samples the body, FB-U models
        move the root themselves, their sampled deltas integrated from the origin); fps: output
        frame rate (default: the model's)."""
        return self.motions(self.generate(speech, **request), fps)

    def synthesize_to_dir(
        self,
        speech: str | Path,
        out: str | Path,
        *,
        fps: float | None = None,
        progress: Progress | None = None,
        formats: tuple[str, ...] = ("bvh",),
        **request,
    ) -> list[Path]:
        """`synthesize` into the folder `out`: sample_000.bvh ..., features.npz (motion (N, T,
        Dm), speech (T, Da), style (T, S) at the model rate, with their channel names) and
        settings.json; all or nothing. Returns the written paths. progress: as in `generate`;
        formats: also sample_000.glb (gltf, fbx) beside each BVH (`write_outputs`)."""
        request = Request.of(request)
        check_formats(formats)  # before the sampling, not after it
        generation = self.generate(speech, progress=progress, **vars(request))
        motions = self.motions(generation, fps)
        arrays = {
            "motion": generation.motion,
            "speech": generation.speech,
            "style": generation.style,
            "motion_names": np.array(self.pipeline.feature_names),
            "speech_names": np.array(self.speech_config.feature_names),
            "style_names": np.array(self.style_names, dtype=str),
        }
        style, root = request.style or {}, request.root
        settings = {
            "moglow_version": moglow.__version__,
            "checkpoint": self.source,
            "checkpoint_step": self.checkpoint.step,
            "speech": str(Path(speech).absolute()) if isinstance(speech, (str, Path)) else "audio samples",
            "samples": request.samples,
            "seed": request.seed,
            "temperature": request.temperature,
            "sampling_scale": getattr(self.model, "sampling_scale", 1.0),
            "level_shift": generation.level_shift,
            "speech_level": generation.speech_level,
            "style": {name: _describe(value) for name, value in style.items()},
            "style_defaults": {name: "50%" for name in self.style_names if name not in style},
            "style_values": {
                name: {"min": float(v.min()), "mean": float(v.mean()), "max": float(v.max())}
                for name, v in zip(self.style_names, generation.style.T)
            },
            "root": None if root is None else str(root),
            "model_fps": self.fps,
            "fps": fps or self.fps,
            "model_frames": int(generation.motion.shape[1]),
            "duration_seconds": generation.motion.shape[1] / self.fps,
            "quantize": self.quantize,
            "model_kind": self.checkpoint.kind,
            "files": [sample_name(i) for i in range(request.samples)],
            "sample_seeds": request.seeds,
        }
        return write_outputs(out, motions, arrays, settings, formats=formats)

    # -- streaming --------------------------------------------------------------------------
    def stream(
        self,
        *,
        sample_rate: int | None = None,
        level_shift: float = 0.0,
        speech_level: float | None = None,
        keep: bool = True,
        **request,
    ):
        """A `StreamingSynthesizer` fed audio chunks at `sample_rate` Hz (default: the
        checkpoint's); request: the fields of `Request`. A stream's level is not known before
        it ends: the same request gives the same motion as `synthesize` when given the
        recording's `speech_level` (relative-level features; not given, it is estimated as the
        audio arrives) or, for absolute levels whose dynamics read the speech, the `level_shift`
        that `synthesize` applied (0 leaves the level as it is). keep=False: the stream keeps
        no past frames (constant memory; see `StreamingSynthesizer`)."""
        if self.baseline:
            raise ConfigError(
                f"the checkpoint {self.source} is the {self.checkpoint.kind} baseline, which predicts a "
                "whole recording at once and does not stream; use synthesize on the complete speech"
            )
        from moglow.synthesis.streaming import StreamingSynthesizer

        return StreamingSynthesizer(self, Request.of(request), sample_rate, level_shift, speech_level, keep)


def _torch_device(device: str | torch.device) -> torch.device:
    """`device` as a torch.device this torch can use; ConfigError naming the fix otherwise."""
    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError, ValueError):
        raise ConfigError(f"`device={device}`: not a torch device; use e.g. cpu, cuda, cuda:1 or mps") from None
    if parsed.type == "cuda":
        if not torch.cuda.is_available():
            raise ConfigError(
                f"`device={device}`: no CUDA GPU is available to this torch ({torch.__version__}); use `device=cpu`"
            )
        count = torch.cuda.device_count()
        if parsed.index is not None and parsed.index >= count:
            gpus = "1 CUDA GPU (cuda:0)" if count == 1 else f"{count} CUDA GPUs (cuda:0 to cuda:{count - 1})"
            raise ConfigError(f"`device={device}`: this machine has {gpus}; use one of them or `device=cpu`")
    if parsed.type == "mps" and not torch.backends.mps.is_available():
        raise ConfigError(
            f"`device={device}`: no Apple MPS GPU is available to this torch ({torch.__version__}); use `device=cpu`"
        )
    return parsed


def _describe(value: StyleValue) -> str | float:
    """A style request value as written to settings.json."""
    if isinstance(value, np.ndarray):
        return f"per-frame array of {len(value)} values"
    return value if isinstance(value, (int, float)) else str(value)


def synthesize_to_dir(
    checkpoint: str | Path,
    speech: str | Path,
    out: str | Path,
    *,
    fps: float | None = None,
    device: str = "cpu",
    quantize: bool = False,
    formats: tuple[str, ...] = ("bvh",),
    **request,
) -> list[Path]:
    """`moglow synthesize`: load the checkpoint and write the samples of `request` (the fields
    of `Request`) into `out` (see `Synthesizer.synthesize_to_dir`), as BVH and `formats`."""
    synthesizer = Synthesizer(checkpoint, device=device, quantize=quantize)
    return synthesizer.synthesize_to_dir(speech, out, fps=fps, formats=formats, **request)
