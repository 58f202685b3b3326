"""Frechet Gesture Distance with a linear motion encoder fitted to a corpus's training split.

Positions: every motion is first projected through the corpus's feature pipeline (transform,
then inverse, at the corpus rate) and taken hip-centric, so held-out truth, generated takes
and the training split are seen alike: for an upper-body corpus the hips' tilt, which is no
feature and which generated takes never show, is replaced by the corpus mean as in training.
Coordinates that never move in the training split (the root, joints rigid to it) are dropped.

Features: windows of `WINDOW` frames (1.6 s at 20 fps) of the kept coordinates' positions and
velocities (frame differences times fps), flattened and standardised per dimension by the
training split's mean and std. Encoder: the top `LATENT` principal components of the
standardised training windows (stride `TRAIN_STRIDE`), scaled so that every code has unit
variance on the training split: a linear autoencoder in closed form. FGD = the Frechet
distance between Gaussians fitted to the codes of the generated and of the reference windows
(stride `STRIDE`): |mu_g - mu_r|^2 + tr(S_g + S_r - 2 (S_g S_r)^(1/2)); 0 for identical sets,
in units of the training split's code variance on every corpus.

Encoders are cached as `<cache>/fgd/<fingerprint>.pt` (cache: $MOGLOW_CACHE, else
~/.cache/moglow), keyed by the corpus fingerprint of `moglow.data.fingerprint.corpus_fingerprint`;
a file given explicitly that was fitted to another corpus or by another version is refused.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from numpy.lib.stride_tricks import sliding_window_view
from scipy.linalg import eigh

from moglow.data.corpus import Corpus, Segment
from moglow.data.fingerprint import corpus_fingerprint
from moglow.errors import ConfigError, CorpusError
from moglow.evaluation.kinematics import at_rate
from moglow.formats.checkpoint import atomic_save
from moglow.motion.pipeline import MotionPipeline
from moglow.motion.skeleton import Motion

FORMAT_VERSION = 2
WINDOW, STRIDE, TRAIN_STRIDE, LATENT = 32, 4, 4, 32
STILL = 1e-6  # a coordinate whose training std is below this fraction of the largest never moves


def default_cache(fingerprint: str) -> Path:
    """Where the encoder of the corpus with `fingerprint` is cached by default."""
    root = Path(os.environ.get("MOGLOW_CACHE") or Path.home() / ".cache" / "moglow")
    return root / "fgd" / f"{fingerprint[:20]}.pt"


def corpus_positions(pipeline: MotionPipeline, motion: Motion) -> np.ndarray:
    """(T, J, 3) hip-centric positions of `motion` as the corpus's features describe it, at the
    corpus rate (a take below that rate is refused: upsampling would invent motion)."""
    fps = pipeline.config.fps
    motion = at_rate(motion, fps, "the FGD corpus rate", f"give takes at {fps:g} fps or more")
    return pipeline.hip_centric_positions(pipeline.inverse(pipeline.transform(motion)))


def segment_positions(corpus: Corpus, segment: Segment) -> np.ndarray:
    """(T, J, 3) hip-centric positions of a corpus segment (its features, inverted)."""
    features = corpus.arrays[segment.file]["motion"][segment.start : segment.stop]
    return corpus.pipeline.hip_centric_positions(corpus.pipeline.inverse(features))


def windows(series: np.ndarray, stride: int = STRIDE) -> np.ndarray:
    """(N, WINDOW * F) flattened windows of `series` (T, ...) with F values a frame, every `stride` frames."""
    flat = series.reshape(len(series), -1)
    if len(flat) < WINDOW:
        return np.zeros((0, WINDOW * flat.shape[1]))
    views = sliding_window_view(flat, WINDOW, axis=0)[::stride]  # (N, F, WINDOW)
    return views.transpose(0, 2, 1).reshape(len(views), -1)


def window_features(positions: np.ndarray, coordinates: np.ndarray, fps: float, stride: int = STRIDE) -> np.ndarray:
    """(N, WINDOW * 2K) windows of the K `coordinates` (flat indices into J * 3) of positions
    (T, J, 3): per frame their positions and velocities (units/s), frames 1..T-1."""
    x = positions.reshape(len(positions), -1)[:, coordinates]
    return windows(np.concatenate([x[1:], np.diff(x, axis=0) * fps], axis=1), stride)


@dataclass
class GestureEncoder:
    """A fitted encoder: coordinates (K,) kept, mean/std (D,) of the windows, components
    (D, LATENT) scaled to unit code variance on the training split, the corpus's pipeline."""

    fingerprint: str
    pipeline: MotionPipeline
    coordinates: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    components: np.ndarray

    @property
    def fps(self) -> float:
        return float(self.pipeline.config.fps)

    def positions(self, motion: Motion) -> np.ndarray:
        """(T, J, 3) positions of `motion` as the encoder sees them (`corpus_positions`)."""
        return corpus_positions(self.pipeline, motion)

    def codes(self, positions: list[np.ndarray]) -> np.ndarray:
        """(N, LATENT) codes of every window of the position arrays (each (T, J, 3))."""
        x = np.concatenate([window_features(p, self.coordinates, self.fps) for p in positions])
        if len(x) < 2:
            raise ConfigError(
                f"FGD needs at least 2 windows of {WINDOW + 1} frames ({(WINDOW + 1) / self.fps:g} s); give longer takes"
            )
        return ((x - self.mean) / self.std) @ self.components

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fields = {k: torch.from_numpy(getattr(self, k)) for k in ("coordinates", "mean", "std", "components")}
        atomic_save({"format_version": FORMAT_VERSION, "corpus_sha256": self.fingerprint, **fields}, path)


def _load(path: Path, fingerprint: str, corpus: Corpus) -> GestureEncoder:
    advice = "delete it or give another path, and it is fitted again"
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # any unreadable file gets the same advice
        raise ConfigError(f"`fgd_encoder={path}`: not a moglow FGD encoder ({type(e).__name__}); {advice}") from None
    if not isinstance(d, dict) or d.get("format_version") != FORMAT_VERSION or d.get("corpus_sha256") != fingerprint:
        raise ConfigError(
            f"{path}: this FGD encoder was trained on another corpus (or another version) than {corpus.directory}; "
            "give `fgd_encoder` a new path (it is trained there for this corpus) or delete the file"
        )
    try:
        arrays = [d[k].numpy() for k in ("coordinates", "mean", "std", "components")]
    except (KeyError, AttributeError) as e:
        raise ConfigError(f"`fgd_encoder={path}`: not a moglow FGD encoder (no {e}); {advice}") from None
    return GestureEncoder(fingerprint, corpus.pipeline, *arrays)


def _principal_components(z: np.ndarray, count: int) -> np.ndarray:
    """(D, count) top principal directions of standardised rows z (N, D), each divided by the
    std of its code and signed so that its largest entry is positive."""
    dim = z.shape[1]
    values, vectors = eigh(z.T @ z / len(z), subset_by_index=[dim - count, dim - 1])
    vectors = vectors[:, ::-1] / np.sqrt(values[::-1])
    largest = vectors[np.argmax(np.abs(vectors), axis=0), np.arange(count)]
    return vectors * np.sign(largest)


def train_encoder(corpus: Corpus, fingerprint: str) -> GestureEncoder:
    """Fit the encoder to the training split (every variant, mirrored included); deterministic."""
    series = [segment_positions(corpus, s) for s in corpus.segments("train")]
    flat = np.concatenate([p.reshape(len(p), -1) for p in series])
    spread = flat.std(axis=0)
    coordinates = np.flatnonzero(spread > STILL * spread.max())
    x = np.concatenate([window_features(p, coordinates, corpus.fps, TRAIN_STRIDE) for p in series])
    if len(x) < 2 * LATENT or len(coordinates) == 0:
        raise CorpusError(
            f"{corpus.directory}: the training split is too short or too still for the FGD encoder "
            f"({len(x)} windows of {WINDOW + 1} frames, {len(coordinates)} moving coordinates); give it more takes"
        )
    mean, std = x.mean(axis=0), x.std(axis=0)
    components = _principal_components((x - mean) / std, LATENT)
    return GestureEncoder(fingerprint, corpus.pipeline, coordinates, mean, std, components)


def gesture_encoder(corpus: str | Path | Corpus, path: str | Path | None = None) -> GestureEncoder:
    """The corpus's encoder: loaded from `path` (default: the cache) or fitted and saved there;
    a cached file of another version is fitted again, a given one is refused."""
    corpus = corpus if isinstance(corpus, Corpus) else Corpus.load(Path(corpus))
    fingerprint = corpus_fingerprint(corpus.directory)
    cached = path is None
    path = default_cache(fingerprint) if cached else Path(path)
    if path.exists():
        try:
            return _load(path, fingerprint, corpus)
        except ConfigError:
            if not cached:
                raise
    encoder = train_encoder(corpus, fingerprint)
    encoder.save(path)
    return encoder


def frechet_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Frechet distance between Gaussians fitted to the rows of a (N, D) and b (M, D)."""
    mu_a, mu_b = a.mean(axis=0), b.mean(axis=0)
    cov_a, cov_b = np.cov(a, rowvar=False), np.cov(b, rowvar=False)
    # tr((S_a S_b)^(1/2)) = sum of the square roots of the eigenvalues of S_a^(1/2) S_b S_a^(1/2),
    # a symmetric PSD matrix: stable for the singular covariances of still motion.
    values, vectors = np.linalg.eigh(cov_a)
    half = (vectors * np.sqrt(np.clip(values, 0.0, None))) @ vectors.T
    cross = np.sqrt(np.clip(np.linalg.eigvalsh(half @ cov_b @ half), 0.0, None)).sum()
    return float(max(0.0, np.sum((mu_a - mu_b) ** 2) + np.trace(cov_a) + np.trace(cov_b) - 2.0 * cross))


def fgd_of_positions(encoder: GestureEncoder, generated: list[np.ndarray], reference: list[np.ndarray]) -> dict:
    """{'fgd', 'generated_windows', 'reference_windows'} of two sets of position arrays (T, J, 3)."""
    g, r = encoder.codes(generated), encoder.codes(reference)
    return {"fgd": frechet_distance(g, r), "generated_windows": len(g), "reference_windows": len(r)}


def fgd(encoder: GestureEncoder, generated: list[Motion], reference: list[Motion]) -> dict:
    """{'fgd', 'generated_windows', 'reference_windows'} of two sets of motions."""
    return fgd_of_positions(
        encoder, [encoder.positions(m) for m in generated], [encoder.positions(m) for m in reference]
    )


def _held_out(corpus: Corpus, split: str) -> list[Segment]:
    """The split's original segments (no augmented variant) of at least two windows."""
    return [s for s in corpus.segments(split) if s.variant == "phase0" and s.length > WINDOW + STRIDE]


def real_floor(encoder: GestureEncoder, corpus: Corpus) -> dict | None:
    """FGD of real against real: the corpus's validation split scored against its test split
    (their original takes at the corpus rate); with 'generated' and 'reference' naming the
    stretches. None if either split has no segment of two windows."""
    val, test = _held_out(corpus, "val"), _held_out(corpus, "test")
    if not val or not test:
        return None

    def named(segments: list[Segment]) -> str:
        return ", ".join(f"{s.take} {s.start_seconds:g}-{s.end_seconds:g} s" for s in segments)

    result = fgd_of_positions(
        encoder, [segment_positions(corpus, s) for s in val], [segment_positions(corpus, s) for s in test]
    )
    return {**result, "generated": f"val: {named(val)}", "reference": f"test: {named(test)}"}
