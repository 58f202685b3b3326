"""Speed of the motion data path on one core: 10 minutes of 60 fps, 75-joint motion.

The zeggs-067 take (30 fps, 75 joints) is resampled to 60 fps and tiled to the length, written
as BVH, then timed: parse (read_bvh), resample (60 -> 20 fps phase sequences), mirror, fit and
features (transform of the three phases and their mirrored copies), inverse. The target is
parse + resample + features under 5 s.

    .venv/bin/python benchmarks/motion_pipeline.py [--minutes 10] [--root full-body]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from moglow.motion.bvh import read_bvh, write_bvh  # noqa: E402
from moglow.motion.pipeline import MotionPipeline, PipelineConfig  # noqa: E402
from moglow.motion.resample import resample  # noqa: E402
from moglow.motion.skeleton import Motion  # noqa: E402

SOURCE = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "zeggs-067" / "067_Speech_2_x_1_0.bvh"


def long_take(minutes: float, fps: float = 60.0) -> Motion:
    """The zeggs-067 take at `fps`, tiled alternately forwards and backwards (no jumps) to
    `minutes`."""
    take = resample(read_bvh(SOURCE), fps)
    frames = int(round(minutes * 60 * fps))
    order = np.concatenate([np.arange(take.num_frames), np.arange(take.num_frames)[::-1]])
    index = np.resize(order, frames)
    return Motion(take.skeleton, fps, take.rotations[index], take.positions[index])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--root", choices=("hip-centric", "full-body"), default="full-body")
    parser.add_argument("--joints", default="full-body")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.bvh"
        write_bvh(long_take(args.minutes), path)
        size_mb = path.stat().st_size / 1e6
        times: dict[str, float] = {}

        start = time.perf_counter()
        motion = read_bvh(path)
        times["parse (read_bvh)"] = time.perf_counter() - start

    start = time.perf_counter()
    pipe = MotionPipeline(PipelineConfig(joints=args.joints, root=args.root, mirror=False), motion.skeleton)
    phases = pipe.to_target_rate(motion)
    times["resample (60 -> 20 fps, 3 phases)"] = time.perf_counter() - start

    start = time.perf_counter()
    mirrored = [pipe.mirror(m) for m in phases]
    times["mirror (3 phases)"] = time.perf_counter() - start

    start = time.perf_counter()
    pipe.fit(phases + mirrored)
    times["fit (mean pose, statistics)"] = time.perf_counter() - start

    start = time.perf_counter()
    features = [pipe.transform(m) for m in phases + mirrored]
    times["features (transform, 6 sequences)"] = time.perf_counter() - start

    start = time.perf_counter()
    pipe.inverse(features[0])
    times["inverse (1 sequence)"] = time.perf_counter() - start

    total = sum(times[k] for k in times if k.startswith(("parse", "resample", "features")))
    print(
        f"{args.minutes:g} min of 60 fps motion: {motion.num_frames} frames x {motion.skeleton.num_joints} "
        f"joints, BVH {size_mb:.1f} MB; {args.joints} joints, {args.root} root, {features[0].shape[1]} features"
    )
    print(f"{'step':<38}{'seconds':>9}")
    for name, seconds in times.items():
        print(f"{name:<38}{seconds:>9.3f}")
    print(f"{'parse + resample + features':<38}{total:>9.3f}   (target < 5 s)")


if __name__ == "__main__":
    main()
