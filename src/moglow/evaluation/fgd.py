"""Frechet Gesture Distance with a small motion autoencoder trained on a corpus's training split.

Input of the autoencoder: windows of `WINDOW` frames (1.6 s at 20 fps) of the hip-centric
positions of the corpus's selected joints at the corpus rate, flattened and standardised by
the training split's mean and std. It is an MLP (input -> 128 -> 32 -> 128 -> input) trained
for `STEPS` Adam steps on the reconstruction error, seeded, so the same corpus gives the same
encoder. FGD = the Frechet distance between Gaussians fitted to the 32-dimensional codes of the
generated and of the reference windows (stride `STRIDE` frames):
|mu_g - mu_r|^2 + tr(S_g + S_r - 2 (S_g S_r)^(1/2)); 0 for identical sets.

Encoders are cached as `<cache>/fgd/<fingerprint>.pt` (cache: $MOGLOW_CACHE, else
~/.cache/moglow), keyed by the corpus fingerprint of `moglow.training.train.corpus_fingerprint`;
a file given explicitly that was trained on another corpus is refused.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from numpy.lib.stride_tricks import sliding_window_view
from torch import nn
from tqdm import tqdm

from moglow.data.corpus import Corpus
from moglow.errors import ConfigError, CorpusError
from moglow.evaluation.kinematics import evaluation_positions
from moglow.formats.checkpoint import atomic_save
from moglow.motion.skeleton import Motion
from moglow.training.train import corpus_fingerprint

FORMAT_VERSION = 1
WINDOW, STRIDE, LATENT, HIDDEN, STEPS, BATCH, SEED = 32, 8, 32, 128, 2000, 64, 0


def default_cache(fingerprint: str) -> Path:
    """Where the encoder of the corpus with `fingerprint` is cached by default."""
    root = Path(os.environ.get("MOGLOW_CACHE") or Path.home() / ".cache" / "moglow")
    return root / "fgd" / f"{fingerprint[:20]}.pt"


def _autoencoder(dim: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(dim, HIDDEN),
        nn.ReLU(),
        nn.Linear(HIDDEN, LATENT),
        nn.Linear(LATENT, HIDDEN),
        nn.ReLU(),
        nn.Linear(HIDDEN, dim),
    )


def windows(positions: np.ndarray, stride: int = STRIDE) -> np.ndarray:
    """(N, WINDOW * J * 3) flattened windows of positions (T, J, 3), every `stride` frames."""
    flat = positions.reshape(len(positions), -1)
    if len(flat) < WINDOW:
        return np.zeros((0, WINDOW * flat.shape[1]))
    views = sliding_window_view(flat, WINDOW, axis=0)[::stride]  # (N, F, WINDOW)
    return views.transpose(0, 2, 1).reshape(len(views), -1)


@dataclass
class GestureEncoder:
    """A trained encoder: joints (selected joint indices), fps, mean/std (D,), the autoencoder."""

    fingerprint: str
    joints: list[int]
    fps: float
    mean: np.ndarray
    std: np.ndarray
    network: nn.Sequential

    def positions(self, motion: Motion) -> np.ndarray:
        """Hip-centric positions (T, J, 3) of `motion`'s encoded joints at the encoder's rate."""
        return evaluation_positions(motion, self.fps)["hip-centric"][:, self.joints]

    @torch.no_grad()
    def codes(self, positions: list[np.ndarray]) -> np.ndarray:
        """(N, LATENT) codes of every window of the position arrays (each (T, J, 3))."""
        x = np.concatenate([windows(p) for p in positions])
        if len(x) < 2:
            raise ConfigError(
                f"FGD needs at least 2 windows of {WINDOW} frames ({WINDOW / self.fps:g} s); give longer takes"
            )
        z = torch.from_numpy(((x - self.mean) / self.std).astype(np.float32))
        return self.network[:3](z).double().numpy()

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_save(
            {
                "format_version": FORMAT_VERSION,
                "corpus_sha256": self.fingerprint,
                "joints": self.joints,
                "fps": self.fps,
                "mean": torch.from_numpy(self.mean),
                "std": torch.from_numpy(self.std),
                "state_dict": self.network.state_dict(),
            },
            path,
        )


def _load(path: Path, fingerprint: str, corpus_dir: Path) -> GestureEncoder:
    try:
        d = torch.load(path, map_location="cpu", weights_only=True)
        network = _autoencoder(len(d["mean"]))
        network.load_state_dict(d["state_dict"])
    except Exception as e:  # any unreadable file gets the same advice
        raise ConfigError(
            f"`fgd_encoder={path}`: not a moglow FGD encoder ({type(e).__name__}); delete it or give another "
            "path, and it is trained again"
        ) from None
    if d.get("format_version") != FORMAT_VERSION or d.get("corpus_sha256") != fingerprint:
        raise ConfigError(
            f"{path}: this FGD encoder was trained on another corpus (or another version) than {corpus_dir}; give "
            "`fgd_encoder` a new path (it is trained there for this corpus) or delete the file"
        )
    return GestureEncoder(
        fingerprint, list(d["joints"]), float(d["fps"]), d["mean"].numpy(), d["std"].numpy(), network.eval()
    )


def train_encoder(corpus: Corpus, fingerprint: str, steps: int = STEPS, seed: int = SEED) -> GestureEncoder:
    """Train the autoencoder on the hip-centric positions of the training split (seeded)."""
    pipeline = corpus.pipeline
    joints = [int(j) for j in pipeline.selected]
    series = []
    for segment in corpus.segments("train"):
        features = corpus.arrays[segment.file]["motion"][segment.start : segment.stop]
        series.append(evaluation_positions(pipeline.inverse(features), corpus.fps)["hip-centric"][:, joints])
    x = np.concatenate([windows(p, stride=2) for p in series])
    if len(x) < BATCH:
        raise CorpusError(
            f"{corpus.directory}: the training split is too short for the FGD encoder "
            f"({len(x)} windows of {WINDOW} frames); give it more takes"
        )
    mean, std = x.mean(axis=0), np.maximum(x.std(axis=0), 1e-3)
    data = torch.from_numpy(((x - mean) / std).astype(np.float32))
    rng = np.random.default_rng(seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        network = _autoencoder(x.shape[1])
    optimiser = torch.optim.Adam(network.parameters(), lr=1e-3)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small matrices: one thread is fastest, and the same on any machine
    try:
        for _ in tqdm(range(steps), desc="FGD encoder", leave=False, disable=None):
            batch = data[rng.integers(len(data), size=BATCH)]
            loss = torch.mean((network(batch) - batch) ** 2)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    finally:
        torch.set_num_threads(threads)
    return GestureEncoder(fingerprint, joints, corpus.fps, mean, std, network.eval())


def gesture_encoder(corpus: str | Path | Corpus, path: str | Path | None = None) -> GestureEncoder:
    """The corpus's encoder: loaded from `path` (default: the cache) or trained and saved there."""
    corpus = corpus if isinstance(corpus, Corpus) else Corpus.load(Path(corpus))
    fingerprint = corpus_fingerprint(corpus.directory)
    path = Path(path) if path is not None else default_cache(fingerprint)
    if path.exists():
        return _load(path, fingerprint, corpus.directory)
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


def fgd(encoder: GestureEncoder, generated: list[Motion], reference: list[Motion]) -> dict:
    """{'fgd', 'generated_windows', 'reference_windows'} of two sets of motions."""
    g = encoder.codes([encoder.positions(m) for m in generated])
    r = encoder.codes([encoder.positions(m) for m in reference])
    return {"fgd": frechet_distance(g, r), "generated_windows": len(g), "reference_windows": len(r)}
