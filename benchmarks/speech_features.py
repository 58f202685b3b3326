"""Time speech features for the 121 s zeggs-9j take on one thread.

    .venv/bin/python benchmarks/speech_features.py [WAV] [--repeats N]

Prints the best of N wall-clock times for loading the WAV and for each feature configuration
(log-mel only, the default; with MFCC; with prosody), and the real-time factor.
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one thread: set before numpy loads its BLAS

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from moglow.audio import SpeechFeatureConfig, load_wav, speech_features  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
DEFAULT_WAV = DATA / "zeggs-9j" / "001_Neutral_0_x_1_0.wav"
CONFIGS = {
    "log-mel 27 (default)": SpeechFeatureConfig(),
    "log-mel 27 + 13 MFCC": SpeechFeatureConfig(mfcc=13),
    "log-mel 27 + prosody": SpeechFeatureConfig(prosody=True),
}


def best_time(fn, repeats: int) -> float:
    """Smallest wall-clock time of `repeats` calls, in seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("wav", nargs="?", type=Path, default=DEFAULT_WAV.resolve())
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    samples, rate = load_wav(args.wav)
    seconds = len(samples) / rate
    print(f"{args.wav.name}: {seconds:.1f} s at {rate} Hz, one thread, best of {args.repeats}")
    print(f"  load_wav                 {best_time(lambda: load_wav(args.wav), args.repeats) * 1000:7.1f} ms")
    for name, config in CONFIGS.items():
        t = best_time(lambda: speech_features(samples, rate, config), args.repeats)
        print(f"  {name:24} {t * 1000:7.1f} ms  ({seconds / t:.0f}x real time)")


if __name__ == "__main__":
    main()
