"""`moglow evaluate` end to end on a slice of the demo corpus, the NLL bottom lines, FGD, bad inputs."""

import json
from dataclasses import replace

import numpy as np
import pytest
import soundfile as sf
import torch
from conftest import ZEGGS_9J

from moglow.audio import load_wav
from moglow.cli import main
from moglow.data.corpus import Corpus
from moglow.evaluation import bottom_lines, flow_nll, gesture_encoder
from moglow.evaluation.fgd import WINDOW, fgd, fgd_of_positions, real_floor
from moglow.motion.bvh import read_bvh, write_bvh
from moglow.motion.skeleton import Motion

TAKE = ZEGGS_9J / "003_Neutral_2_x_1_0"
SPLIT = "val=003_Neutral_2_x_1_0:70-90,test=003_Neutral_2_x_1_0:90-130"  # the demo's split
START, SECONDS = 90.0, 8.0  # the evaluated slice of the test speech


@pytest.fixture(scope="session")
def corpus(data_dir, tmp_path_factory):
    from moglow.data.prepare import prepare_corpus

    return prepare_corpus(
        data_dir / "zeggs-9j", tmp_path_factory.mktemp("eval") / "corpus", split=SPLIT, progress=False
    )


@pytest.fixture(scope="session")
def run(corpus, tmp_path_factory):
    from moglow.training.train import train

    out = tmp_path_factory.mktemp("eval") / "run"
    return train(corpus, out, preset="tiny", style="height", overrides=["progress_bar=false", "dev_samples=0"])


@pytest.fixture(scope="session")
def slice_files(corpus, tmp_path_factory):
    """truth/test.bvh and speech/test.wav: SECONDS of the test split."""
    root = tmp_path_factory.mktemp("slice")
    motion = read_bvh(TAKE.with_suffix(".bvh"))
    (root / "truth").mkdir()
    (root / "speech").mkdir()
    write_bvh(motion.slice(int(START * motion.fps), int((START + SECONDS) * motion.fps)), root / "truth" / "test.bvh")
    samples, rate = load_wav(TAKE.with_suffix(".wav"))
    sf.write(root / "speech" / "test.wav", samples[int(START * rate) : int((START + SECONDS) * rate)], rate)
    return root


@pytest.fixture(scope="session")
def generated(run, slice_files):
    from moglow.synthesis import synthesize_to_dir

    folders = []
    for level in ("15%", "85%"):
        folder = slice_files / "gen" / f"height{level[:-1]}"
        synthesize_to_dir(run, slice_files / "speech" / "test.wav", folder, samples=2, seed=3, style={"height": level})
        folders.append(folder)
    return folders


@pytest.fixture(scope="session")
def encoder_file(corpus, tmp_path_factory):
    path = tmp_path_factory.mktemp("fgd") / "encoder.pt"
    gesture_encoder(corpus, path)
    return path


def test_bottom_lines_reproduce_the_issue_figures(corpus):
    """Issue 10: the linear AR on the tau past poses scores -1.71 / -0.72 / -1.15 nats per
    channel on train / val / test of the demo corpus (every frame with tau past poses)."""
    got = {split: bottom_lines(corpus, split)["linear_ar"]["nll_channel"] for split in ("train", "val", "test")}
    assert got == pytest.approx({"train": -1.71, "val": -0.72, "test": -1.15}, abs=0.01)
    val = bottom_lines(corpus, "val")
    assert val["frames"] == 400 - 5 and val["channels"] == 24
    assert val["standard_normal"]["nll_channel"] > val["previous_pose"]["nll_channel"] > val["linear_ar"]["nll_channel"]


def test_flow_nll_scores_the_bottom_lines_frames(run, corpus):
    result = flow_nll(run, corpus, "val")
    # tiny: windows of 16 frames, tau 2, lookahead 2: 12 scored frames each; 400 val frames
    assert result["windows"] == 25 and result["frames"] == 25 * 12 and result["channels"] == 24
    assert np.isfinite(result["flow"]["nll_frame"])
    assert result["flow"]["nll_channel"] == pytest.approx(result["flow"]["nll_frame"] / 24)
    same = bottom_lines(corpus, "val", tau=2, lookahead=2, window_frames=16)
    assert result["bottom_lines"]["linear_ar"] == same["linear_ar"]


def test_fgd_encoder_is_reproducible_and_identical_sets_score_zero(corpus, encoder_file, slice_files, tmp_path):
    truth = read_bvh(slice_files / "truth" / "test.bvh")
    encoder = gesture_encoder(corpus, encoder_file)  # loaded from the file
    assert fgd(encoder, [truth], [truth])["fgd"] == pytest.approx(0.0, abs=1e-6)
    still = truth.slice(0, 1)
    still = type(truth)(
        truth.skeleton,
        truth.fps,
        np.repeat(still.rotations, truth.num_frames, 0),
        np.repeat(still.positions, truth.num_frames, 0),
    )
    assert fgd(encoder, [still], [truth])["fgd"] > 1.0
    again = gesture_encoder(corpus, tmp_path / "again.pt")  # trained again from the same seed
    codes = [e.codes([e.positions(truth)]) for e in (encoder, again)]
    np.testing.assert_allclose(codes[0], codes[1], rtol=1e-5, atol=1e-5)


def _shuffled(positions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """positions (T, J, 3) cut to whole WINDOW-frame blocks, the frames of each block in random order."""
    blocks = positions[: len(positions) // WINDOW * WINDOW].reshape(-1, WINDOW, *positions.shape[1:])
    order = np.argsort(rng.random(blocks.shape[:2]), axis=1)
    return np.take_along_axis(blocks, order[:, :, None, None], axis=1).reshape(-1, *positions.shape[1:])


def test_fgd_ranks_held_out_real_motion_below_degraded_motion(corpus, encoder_file):
    """Issue 22: against the val split (003 70-90 s), the test split's real stretches (90-130,
    90-110, 110-130 s) score lower than the mean pose held still, the test truth with 2 cm
    Gaussian jitter and with its frames shuffled inside each window; FGD rises with jitter of
    0.5, 1, 2 and 4 cm. The floor (val against test from the corpus) lies below the mean pose."""
    encoder = gesture_encoder(corpus, encoder_file)
    take = read_bvh(TAKE.with_suffix(".bvh"))

    def stretch(start: float, end: float) -> np.ndarray:
        return encoder.positions(take.slice(round(start * take.fps), round(end * take.fps)))

    reference, truth = [stretch(70, 90)], stretch(90, 130)

    def score(positions: np.ndarray) -> float:
        return fgd_of_positions(encoder, [positions], reference)["fgd"]

    mean = Corpus.load(corpus).pipeline.mean_pose()
    hold = np.zeros(len(truth), dtype=np.int64)
    still = score(encoder.positions(Motion(mean.skeleton, mean.fps, mean.rotations[hold], mean.positions[hold])))
    rng = np.random.default_rng(0)
    jitter = [score(truth + rng.normal(0.0, cm, truth.shape)) for cm in (0.5, 1.0, 2.0, 4.0)]
    real = [score(p) for p in (truth, stretch(90, 110), stretch(110, 130))]
    assert max(real) < min(still, jitter[2], score(_shuffled(truth, rng)))
    assert np.all(np.diff(jitter) > 0), jitter
    floor = real_floor(encoder, Corpus.load(corpus))
    assert floor["fgd"] < still and floor["generated"] == "val: 003_Neutral_2_x_1_0 70-90 s"
    assert floor["reference"].startswith("test: 003_Neutral_2_x_1_0 90-")


def test_a_cached_encoder_of_the_old_format_is_fitted_again(corpus, encoder_file, tmp_path, monkeypatch):
    from moglow.evaluation.fgd import FORMAT_VERSION, default_cache

    monkeypatch.setenv("MOGLOW_CACHE", str(tmp_path))
    fitted = gesture_encoder(corpus, encoder_file)
    stale = default_cache(fitted.fingerprint)
    stale.parent.mkdir(parents=True)
    torch.save({"format_version": 1, "corpus_sha256": fitted.fingerprint, "state_dict": {}}, stale)
    again = gesture_encoder(corpus)
    np.testing.assert_array_equal(again.components, fitted.components)
    assert torch.load(stale, weights_only=True)["format_version"] == FORMAT_VERSION


def _evaluate(capsys, *args):
    code = main(["evaluate", *map(str, args)])
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def test_evaluate_end_to_end(generated, slice_files, corpus, run, encoder_file, tmp_path, capsys):
    out = tmp_path / "report"
    code, text = _evaluate(
        capsys,
        *generated,
        "--reference",
        slice_files / "truth",
        "--speech",
        slice_files / "speech",
        "--corpus",
        corpus,
        "--checkpoint",
        run,
        "--fgd-encoder",
        encoder_file,
        "--out",
        out,
    )
    assert code == 0, text
    report = json.loads((out / "report.json").read_text())
    assert set(report["groups"]) == {"height15", "height85"}
    assert report["reference"]["frames"] == SECONDS * 20 and report["groups"]["height15"]["takes"] == 2
    ratio = report["kinematics"]["groups"]["height15"]["ratio"]["hip-centric"]["hands"]
    assert all(v > 0 for v in ratio.values())
    assert 0 <= report["histograms"]["height85"]["hands"]["speed"]["hellinger"] <= 1
    assert report["fgd"]["groups"]["height15"]["fgd"] > 0 and report["fgd"]["floor"]["fgd"] > 0
    assert 0 <= report["beats"]["reference"]["score"] <= 1 and report["beats"]["sigma_seconds"] == 0.1
    assert report["diversity"]["height15"]["between_samples"] > 0 and report["diversity"]["height15"]["to_truth"] > 0
    assert set(report["nll"]["splits"]) == {"val", "test"}
    [style] = report["style"]
    assert style["channel"] == "height" and list(style["levels"]) == ["15%", "85%"]
    assert isinstance(style["ordered"], bool) and isinstance(style["iqr_narrower"], bool)
    files = {p.name for p in out.iterdir()}
    assert {"report.json", "report.md", "kinematics_height15.png", style["plot"]} <= files
    md = (out / "report.md").read_text()
    assert "## Held-out negative log-likelihood" in md and "linear AR" in md and "sigma = 0.1 s" in md
    assert "p shifted" in md and "| floor: real vs real |" in md and "val: 003_Neutral_2_x_1_0 70-90 s" in md


def test_truth_against_itself(slice_files, tmp_path, capsys):
    out = tmp_path / "self"
    truth = slice_files / "truth"
    code, text = _evaluate(capsys, truth, "--reference", truth, "--speech", slice_files / "speech", "--out", out)
    assert code == 0, text
    report = json.loads((out / "report.json").read_text())
    ratios = report["kinematics"]["groups"]["truth"]["ratio"]
    assert all(r == pytest.approx(1.0) for v in ratios.values() for g in v.values() for r in g.values())
    assert report["histograms"]["truth"]["hands"]["speed"]["hellinger"] == pytest.approx(0.0, abs=1e-7)
    assert report["diversity"]["truth"]["to_truth"] == 0.0
    assert report["beats"]["groups"]["truth"]["score"] == report["beats"]["reference"]["score"]
    shifted = report["beats"]["reference"]
    assert shifted["shifts"] > 0 and 0 < shifted["shifted_p"] <= 1 and 0 <= shifted["shifted_mean"] <= 1
    assert shifted["take_p"] == [shifted["shifted_p"]] and report["beats"]["shift_step_seconds"] == 0.5
    assert report["fgd"] is None and report["nll"] is None


def _refused(capsys, tmp_path, *args, expect: str):
    out = tmp_path / "refused"
    code, text = _evaluate(capsys, *args, "--out", out)
    assert code == 2, text
    assert expect in text and "Traceback" not in text
    assert not out.exists() and not list(tmp_path.glob(".refused*"))  # nothing half-written
    return text


def test_bad_inputs_exit_2_and_write_nothing(slice_files, generated, corpus, encoder_file, tmp_path, capsys, data_dir):
    truth = slice_files / "truth"
    other = data_dir / "fixtures" / "bvh" / "beat_10_kieks_0_96_96_1.bvh"
    _refused(capsys, tmp_path, other, "--reference", truth, expect=str(other))
    empty = tmp_path / "empty"
    empty.mkdir()
    _refused(capsys, tmp_path, empty, "--reference", truth, expect="holds no BVH")
    slow = tmp_path / "slow.bvh"
    motion = read_bvh(truth / "test.bvh")
    write_bvh(type(motion)(motion.skeleton, 10.0, motion.rotations[::6], motion.positions[::6]), slow)
    _refused(capsys, tmp_path, slow, "--reference", truth, expect="below the evaluation rate")
    short = tmp_path / "short"
    short.mkdir()
    samples, rate = load_wav(slice_files / "speech" / "test.wav")
    sf.write(short / "test.wav", samples[: rate * 2], rate)
    _refused(capsys, tmp_path, generated[0], "--reference", truth, "--speech", short, expect="s of speech for")
    foreign = tmp_path / "foreign.pt"
    encoder = gesture_encoder(corpus, encoder_file)
    replace(encoder, fingerprint="another corpus").save(foreign)
    old = tmp_path / "version1.pt"  # an encoder saved before the format changed
    torch.save({"format_version": 1, "corpus_sha256": encoder.fingerprint, "state_dict": {}}, old)
    for path in (foreign, old):
        text = _refused(
            capsys,
            tmp_path,
            generated[0],
            "--reference",
            truth,
            "--corpus",
            corpus,
            "--fgd-encoder",
            path,
            expect=str(path),
        )
        assert "another corpus (or another version)" in text
