"""WAV loading: any rate from 8 to 48 kHz, any channel count, 16/24/32-bit integer or float.

Everything libsndfile reads (WAV, WAVEX, RF64, FLAC, AIFF, ...) is accepted except MP3 and
MP4/M4A: compressed formats pad and delay the audio by an encoder-dependent number of samples,
which would shift speech against the motion, so the user is asked to convert them explicitly.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import soundfile as sf

from moglow.errors import AudioError
from moglow.formats.reading import regular_file_size

MIN_SAMPLE_RATE = 8000
MAX_SAMPLE_RATE = 48000
_HEAD_BYTES = 512
_MAX_CHUNKS = 1000  # RIFF chunks looked through for the data chunk


def load_wav(path: str | Path) -> tuple[np.ndarray, int]:
    """Read an audio file as (samples float32 (N,) mono in [-1, 1], sample_rate in Hz).

    Channels are averaged. Integer PCM is scaled by 2^-(bits-1); float samples beyond full
    scale are clipped to [-1, 1], as an integer export would do. Raises AudioError naming the
    file and the fix for a missing, unreadable, empty or non-audio file, for NaN/inf samples
    and for sample rates outside 8-48 kHz.
    """
    path = Path(path)
    _check_file(path)
    try:
        with sf.SoundFile(path) as f:
            _check_sample_rate(path, f.samplerate)
            data = f.read(dtype="float32", always_2d=True)
            rate = int(f.samplerate)
    except sf.SoundFileError as e:
        raise _unreadable(path, e) from None
    if data.shape[0] == 0:
        raise AudioError(f"{path}: holds no audio samples (0 frames); re-export the recording")
    _check_finite(path, data, rate)
    return np.clip(as_mono_float(data, str(path)), -1.0, 1.0), rate


def wav_blocks(path: str | Path, block_seconds: float = 10.0) -> tuple[int, int, Iterator[np.ndarray]]:
    """(sample_rate Hz, num_samples, blocks) of an audio file read block by block: each block
    float32 (n,) mono in [-1, 1] of about `block_seconds`, checked and mixed down as `load_wav`
    does, so that memory stays bounded by a block whatever the file's length. The header is
    checked at once; the samples as the blocks are read."""
    path = Path(path)
    _check_file(path)
    try:
        with sf.SoundFile(path) as f:
            _check_sample_rate(path, f.samplerate)
            rate, frames = int(f.samplerate), int(f.frames)
    except sf.SoundFileError as e:
        raise _unreadable(path, e) from None
    if frames == 0:
        raise AudioError(f"{path}: holds no audio samples (0 frames); re-export the recording")

    def blocks() -> Iterator[np.ndarray]:
        done = 0
        with sf.SoundFile(path) as f:
            for data in f.blocks(blocksize=max(1, int(block_seconds * rate)), dtype="float32", always_2d=True):
                _check_finite(path, data, rate, offset=done)
                done += len(data)
                mono = data[:, 0] if data.shape[1] == 1 else data.mean(axis=1, dtype=np.float32)  # as as_mono_float
                yield np.clip(mono, -1.0, 1.0)

    return rate, frames, blocks()


def _unreadable(path: Path, error: Exception) -> AudioError:
    return AudioError(
        f"{path}: cannot be read as audio ({error}); check that it is a WAV file, or convert it "
        f"with {_ffmpeg_hint(path)}"
    )


def as_mono_float(samples: np.ndarray, source: str) -> np.ndarray:
    """Mono float32 samples (N,) of float samples (N,) or (N, channels) in [-1, 1]; channels
    are averaged.

    Raises AudioError naming `source` and the fix for integer or other non-float dtypes
    (unscaled PCM), for arrays that are not 1-D or 2-D, and for 2-D arrays with more channels
    than samples (they look like (channels, N)).
    """
    x = np.asarray(samples)
    if not np.issubdtype(x.dtype, np.floating):
        raise AudioError(f"{source}: samples are {x.dtype}; pass float samples in [-1, 1]{_scaling_hint(x.dtype)}")
    if x.ndim not in (1, 2):
        raise AudioError(
            f"{source}: samples have shape {x.shape}; pass a 1-D array (samples,) or a 2-D array (samples, channels)"
        )
    if x.ndim == 1:
        return x.astype(np.float32, copy=False)
    if x.shape[1] > x.shape[0]:
        raise AudioError(
            f"{source}: samples have shape {x.shape}, more channels ({x.shape[1]}) than samples ({x.shape[0]}); "
            "pass (samples, channels), e.g. the transpose `audio.T` of a (channels, samples) array"
        )
    return x.mean(axis=1, dtype=np.float32) if x.shape[1] > 1 else x[:, 0].astype(np.float32, copy=False)


def _scaling_hint(dtype: np.dtype) -> str:
    """How to turn integer PCM of `dtype` into float samples ('' for other dtypes)."""
    if not np.issubdtype(dtype, np.integer):
        return ""
    full = 2 ** (8 * dtype.itemsize - 1)
    if np.issubdtype(dtype, np.unsignedinteger):
        return f": convert {dtype} samples with `(audio - {full}) / {full}`"
    return f": divide {dtype} samples by {full} (`audio / {full}`)"


def audio_info(path: str | Path) -> tuple[int, int]:
    """(sample_rate Hz, frames) of an audio file, checked as `load_wav` checks it (a regular file
    of audio, not truncated, a supported rate, at least one sample) without reading its samples."""
    path = Path(path)
    _check_file(path)
    try:
        info = sf.info(str(path))
    except (sf.SoundFileError, RuntimeError) as e:
        raise _unreadable(path, e) from None
    _check_sample_rate(path, info.samplerate)
    if info.frames == 0:
        raise AudioError(f"{path}: holds no audio samples (0 frames); re-export the recording")
    return int(info.samplerate), int(info.frames)


def _check_file(path: Path) -> None:
    """AudioError unless `path` is a regular file of audio data whose WAV header (if it has one)
    announces no more audio than the file holds."""
    size = regular_file_size(path, AudioError)
    head = _read_head(path)
    _reject_non_audio(path, head)
    if head[:4] == b"RIFF" and head[8:12] == b"WAVE":
        _check_wav_length(path, size)


def _check_wav_length(path: Path, size: int) -> None:
    """AudioError if the data chunk of the RIFF WAV `path` (of `size` bytes) announces more bytes
    than follow it: the file was cut short (a copy or recording interrupted)."""
    with open(path, "rb") as f:
        at = 12
        for _ in range(_MAX_CHUNKS):
            f.seek(at)
            header = f.read(8)
            if len(header) < 8:
                return  # no data chunk: libsndfile says what is wrong
            chunk, length = header[:4], struct.unpack("<I", header[4:])[0]
            if chunk == b"data":
                held = size - at - 8
                if length > held:
                    raise AudioError(
                        f"{path}: is truncated: its header announces {length} bytes of audio but the file holds "
                        f"{held} ({held / max(length, 1):.0%}); copy or export the recording again"
                    )
                return
            at += 8 + length + (length & 1)  # chunks are padded to an even length


def _read_head(path: Path) -> bytes:
    """The first bytes of the file, with an AudioError for anything that stops opening it."""
    try:
        with open(path, "rb") as f:
            return f.read(_HEAD_BYTES)
    except FileNotFoundError:
        raise AudioError(f"{path}: no such file; check the path") from None
    except IsADirectoryError:
        raise AudioError(f"{path}: is a folder, not a WAV file; give the path of the .wav file") from None
    except PermissionError:
        raise AudioError(f"{path}: permission denied; make the file readable (chmod +r)") from None
    except OSError as e:
        raise AudioError(f"{path}: cannot be opened ({e.strerror})") from None


def _reject_non_audio(path: Path, head: bytes) -> None:
    """AudioError for an empty file, a text file, or MP3/MP4 data under a .wav name."""
    if not head:
        raise AudioError(f"{path}: is empty (0 bytes); re-export the recording")
    kind = _compressed_kind(head)
    if kind:
        raise AudioError(f"{path}: looks like {kind} data, not WAV; convert it to WAV with {_ffmpeg_hint(path)}")
    if _looks_like_text(head):
        raise AudioError(f"{path}: is a text file, not audio; give the path of a WAV recording")


def _compressed_kind(head: bytes) -> str | None:
    """'MP3' for an ID3 tag or an MPEG audio frame sync, 'MP4/M4A' for an ISO media box, else None."""
    if head.startswith(b"ID3"):
        return "MP3"
    if len(head) >= 2 and head[0] == 0xFF and head[1] & 0xE0 == 0xE0 and (head[1] >> 1) & 0b11:
        return "MP3"  # 11 sync bits, then a layer field that is not the reserved 00
    if head[4:8] == b"ftyp":
        return "MP4/M4A"
    return None


def _looks_like_text(head: bytes) -> bool:
    """True if the bytes decode as UTF-8 without control characters (audio headers hold NULs)."""
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as e:
        if e.start < len(head) - 3:  # not just a character cut at the end of the head
            return False
        text = head[: e.start].decode("utf-8")
    return all(c.isprintable() or c in "\t\r\n\f" for c in text)


def _check_sample_rate(path: Path, rate: int) -> None:
    if not MIN_SAMPLE_RATE <= rate <= MAX_SAMPLE_RATE:
        raise AudioError(
            f"{path}: sample rate {rate} Hz is not supported (supported: {MIN_SAMPLE_RATE}-"
            f"{MAX_SAMPLE_RATE} Hz); resample it with {_ffmpeg_hint(path)}"
        )


def _check_finite(path: Path, data: np.ndarray, rate: int, offset: int = 0) -> None:
    """AudioError if samples (n, channels), the first at sample `offset`, hold NaN or inf."""
    bad = ~np.isfinite(data)
    if bad.any():
        first = offset + int(np.flatnonzero(bad.any(axis=1))[0])
        raise AudioError(
            f"{path}: {int(bad.sum())} samples are NaN or infinite (first at sample {first}, "
            f"{first / rate:.3f} s); the file is corrupt, re-export the recording"
        )


def _ffmpeg_hint(path: Path) -> str:
    return f'`ffmpeg -i "{path}" -ac 1 -ar 16000 "{path.with_name(path.stem + "_16k.wav")}"`'
