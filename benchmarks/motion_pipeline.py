"""Speed of the motion data path on one core: 10 minutes of 60 fps, 75-joint motion.

The zeggs-067 take (30 fps, 75 joints) is resampled to 60 fps and tiled to the length, written
as BVH, then timed: parse (read_bvh), resample (60 -> 20 fps phase sequences; a slerp resampling to 24 fps for
comparison), mirror, fit and features (transform of the three phases and their mirrored
copies), inverse. The target is parse + resample + features under 5 s.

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
from moglow.motion.pipeline import ROOT_MODES, MotionPipeline, PipelineConfig  # noqa: E402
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


def run_once(path: Path, joints: str, root: str) -> tuple[dict[str, tuple[float, float]], Motion, int]:
    """One pass of every step: {step: (wall seconds, CPU seconds)}, the parsed take, features D."""
    times: dict[str, tuple[float, float]] = {}

    def timed(name, fn):
        wall, cpu = time.perf_counter(), time.process_time()
        out = fn()
        times[name] = (time.perf_counter() - wall, time.process_time() - cpu)
        return out

    motion = timed("parse (read_bvh)", lambda: read_bvh(path))
    pipe = MotionPipeline(PipelineConfig(joints=joints, root=root, mirror=False), motion.skeleton)
    phases = timed("resample (60 -> 20 fps, 3 phases)", lambda: pipe.to_target_rate(motion))
    timed("(slerp resample 60 -> 24 fps)", lambda: resample(motion, 24.0))
    mirrored = timed("mirror (3 phases)", lambda: [pipe.mirror(m) for m in phases])
    timed("fit (mean pose, statistics)", lambda: pipe.fit(phases + mirrored))
    features = timed("features (transform, 6 sequences)", lambda: [pipe.transform(m) for m in phases + mirrored])
    timed("inverse (1 sequence)", lambda: pipe.inverse(features[0]))
    return times, motion, features[0].shape[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--joints", default="full-body")
    parser.add_argument("--root", choices=ROOT_MODES, default="deltas")
    parser.add_argument("--repeat", type=int, default=3, help="passes; the table shows each step's fastest")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.bvh"
        write_bvh(long_take(args.minutes), path)
        size_mb = path.stat().st_size / 1e6
        runs = [run_once(path, args.joints, args.root) for _ in range(args.repeat)]
    motion, dim = runs[0][1], runs[0][2]
    best = {name: tuple(min(r[0][name][i] for r in runs) for i in range(2)) for name in runs[0][0]}
    print(
        f"{args.minutes:g} min of 60 fps motion: {motion.num_frames} frames x {motion.skeleton.num_joints} "
        f"joints, BVH {size_mb:.1f} MB; {args.joints} joints, {args.root} root, {dim} features; "
        f"best of {args.repeat}, one thread"
    )
    print(f"{'step':<38}{'wall s':>9}{'CPU s':>9}")
    for name, (wall, cpu) in best.items():
        print(f"{name:<38}{wall:>9.3f}{cpu:>9.3f}")
    counted = [best[k] for k in best if k.startswith(("parse", "resample", "features"))]
    print(
        f"{'parse + resample + features':<38}{sum(w for w, _ in counted):>9.3f}{sum(c for _, c in counted):>9.3f}"
        "   (target < 5 s)"
    )


if __name__ == "__main__":
    main()
