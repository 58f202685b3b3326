"""Tests of moglow.data.corpus and moglow.data.windows on small synthetic corpora."""

from __future__ import annotations

import json
import tracemalloc
import zipfile

import numpy as np
import pytest
import torch

from moglow.data.corpus import Corpus, Segment
from moglow.data.describe import describe_corpus
from moglow.data.manifest import FORMAT_VERSION
from moglow.data.npz import save_npz
from moglow.data.windows import OrderedWindowDataset, WindowDataset
from moglow.errors import CorpusError

DIMS = {"motion": 3, "speech": 2, "style": 1}


def synthetic_corpus(tmp_path, lengths: dict[str, tuple[int, str]]) -> tuple[Corpus, dict]:
    """A corpus on disk with one array file per entry {file: (frames, split)}; motion[t, 0] is
    a global frame counter, so windows can be traced back to where they were cut."""
    (tmp_path / "arrays").mkdir(parents=True)
    manifest = {
        "format_version": FORMAT_VERSION,
        "fps": 20.0,
        "features": {k: [f"{k}_{i}" for i in range(d)] for k, d in DIMS.items()},
        "segments": [],
        "files": {},
    }
    counter = 0
    for name, (frames, split) in lengths.items():
        data = {k: np.zeros((frames, d), np.float32) for k, d in DIMS.items()}
        data["motion"][:, 0] = counter + np.arange(frames)
        data["speech"][:, 1] = np.arange(frames)
        counter += frames
        file = f"arrays/{name}.npz"
        save_npz(tmp_path / file, data)
        manifest["files"][file] = {"bytes": (tmp_path / file).stat().st_size, "frames": frames}
        manifest["segments"].append(Segment(file, name, "phase0", split, 0, frames, 0.0, frames / 20.0).to_dict())
    (tmp_path / "manifest.json").write_text(json.dumps(manifest, sort_keys=True))
    return Corpus.load(tmp_path), manifest


@pytest.fixture
def corpus(tmp_path):
    return synthetic_corpus(tmp_path, {"a": (100, "train"), "b": (30, "train"), "c": (8, "train"), "d": (50, "val")})[0]


def test_npz_is_byte_reproducible_and_loadable(tmp_path):
    arrays = {"x": np.arange(6, dtype=np.float32).reshape(3, 2), "y": np.ones(2)}
    save_npz(tmp_path / "one.npz", arrays)
    save_npz(tmp_path / "two.npz", dict(reversed(list(arrays.items()))))
    assert (tmp_path / "one.npz").read_bytes() == (tmp_path / "two.npz").read_bytes()
    with np.load(tmp_path / "one.npz") as npz:
        np.testing.assert_array_equal(npz["x"], arrays["x"])
    with zipfile.ZipFile(tmp_path / "one.npz") as z:
        assert {i.date_time for i in z.infolist()} == {(1980, 1, 1, 0, 0, 0)}


def test_segments_by_split(corpus):
    assert [s.take for s in corpus.segments("train")] == ["a", "b", "c"]
    assert [s.length for s in corpus.segments("val")] == [50]
    assert corpus.segments("test") == []
    with pytest.raises(CorpusError, match="train, val, test"):
        corpus.segments("training")


def test_window_items_are_float32_tensors_cut_from_one_segment(corpus):
    data = WindowDataset(corpus, "train", window_frames=20, seed=0)
    assert len(data) == (100 + 30 + 8) // 20
    item = data[0]
    assert set(item) == {"motion", "speech", "style"}
    assert {k: tuple(v.shape) for k, v in item.items()} == {"motion": (20, 3), "speech": (20, 2), "style": (20, 1)}
    assert all(v.dtype == torch.float32 for v in item.values())
    for i in range(len(data)):
        frames = data[i]["motion"][:, 0]
        assert torch.all(torch.diff(frames) == 1)  # consecutive frames of one segment
        assert frames[0] < 100 - 19 or 100 <= frames[0] <= 130 - 20  # never across a + b
    batch = next(iter(torch.utils.data.DataLoader(data, batch_size=4)))
    assert batch["motion"].shape == (4, 20, 3)


def test_windows_are_deterministic_per_seed_epoch_and_index(corpus):
    one = WindowDataset(corpus, "train", 20, seed=7)
    two = WindowDataset(corpus, "train", 20, seed=7)
    assert torch.equal(one[3]["motion"], two[3]["motion"])
    starts = lambda d: [int(d[i]["motion"][0, 0]) for i in range(len(d))]  # noqa: E731
    first = starts(one)
    one.set_epoch(1)
    assert starts(one) != first
    one.set_epoch(0)
    assert starts(one) == first
    assert starts(WindowDataset(corpus, "train", 20, seed=8)) != first
    with pytest.raises(IndexError):
        one[len(one)]


def test_windows_are_the_same_in_dataloader_workers(corpus):
    data = WindowDataset(corpus, "train", 20, seed=3)
    data.set_epoch(2)
    in_process = torch.stack([data[i]["motion"] for i in range(len(data))])
    loader = torch.utils.data.DataLoader(data, batch_size=len(data), num_workers=2)
    torch.testing.assert_close(next(iter(loader))["motion"], in_process)


def test_windows_are_uniform_over_positions(corpus):
    """Segments are drawn in proportion to their window positions: a has 81, b 11, c none."""
    data = WindowDataset(corpus, "train", 20, seed=0)
    starts = []
    for epoch in range(60):
        data.set_epoch(epoch)
        starts += [int(data[i]["motion"][0, 0]) for i in range(len(data))]
    starts = np.array(starts)
    in_b = np.mean(starts >= 100)
    assert abs(in_b - 11 / 92) < 0.05
    assert starts.min() >= 0 and starts.max() <= 110


def test_window_longer_than_every_segment_is_an_error(corpus):
    with pytest.raises(CorpusError, match="longest has 100"):
        WindowDataset(corpus, "train", 101, seed=0)
    with pytest.raises(CorpusError, match="test"):
        OrderedWindowDataset(corpus, "test", 10)


def test_ordered_windows_cover_the_split_without_overlap(corpus):
    data = OrderedWindowDataset(corpus, "train", 10)
    starts = [int(data[i]["motion"][0, 0]) for i in range(len(data))]
    assert starts == [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110, 120]  # c (8 frames) too short
    val = OrderedWindowDataset(corpus, "val", 25)
    assert len(val) == 2 and torch.equal(val[1]["speech"][:, 1], torch.arange(25, 50, dtype=torch.float32))


def test_loaded_corpus_uses_at_most_twice_its_arrays_memory(tmp_path):
    synthetic_corpus(tmp_path, {f"take{i}": (50_000, "train") for i in range(4)})
    tracemalloc.start()
    try:
        corpus = Corpus.load(tmp_path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    size = sum(a.nbytes for data in corpus.arrays.values() for a in data.values())
    assert size == 4 * 50_000 * 6 * 4
    assert peak < 2 * size


def test_load_refuses_other_format_versions(tmp_path):
    _, manifest = synthetic_corpus(tmp_path, {"a": (10, "train")})
    manifest["format_version"] = FORMAT_VERSION + 1
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(CorpusError, match=r"format_version 2.*re-run moglow prepare"):
        Corpus.load(tmp_path)


def test_load_refuses_incomplete_or_damaged_folders(tmp_path):
    with pytest.raises(CorpusError, match="no such corpus"):
        Corpus.load(tmp_path / "nothing")
    _, manifest = synthetic_corpus(tmp_path, {"a": (10, "train"), "b": (12, "val")})
    (tmp_path / "manifest.json").rename(tmp_path / "manifest.json.bak")
    with pytest.raises(CorpusError, match="manifest.json is missing.*interrupted"):
        Corpus.load(tmp_path)
    (tmp_path / "manifest.json.bak").rename(tmp_path / "manifest.json")
    (tmp_path / "arrays" / "b.npz").unlink()
    with pytest.raises(CorpusError, match=r"b\.npz: missing"):
        Corpus.load(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(CorpusError, match="not valid JSON"):
        Corpus.load(tmp_path)


def test_load_checks_segments_against_their_files(tmp_path):
    _, manifest = synthetic_corpus(tmp_path, {"a": (10, "train")})
    manifest["segments"][0]["stop"] = 11
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(CorpusError, match="segment 0-11 of arrays/a.npz lies outside its 10 frames"):
        Corpus.load(tmp_path)


def test_load_checks_array_layout(tmp_path):
    _, manifest = synthetic_corpus(tmp_path, {"a": (10, "train")})
    save_npz(tmp_path / "arrays" / "a.npz", {k: np.zeros((10, 9), np.float32) for k in DIMS})
    manifest["files"]["arrays/a.npz"]["bytes"] = (tmp_path / "arrays" / "a.npz").stat().st_size
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(CorpusError, match="do not match the manifest"):
        Corpus.load(tmp_path)


def test_damaged_files_are_corpus_errors_not_tracebacks(tmp_path):
    corpus, manifest = synthetic_corpus(tmp_path, {"a": (10, "train")})
    with pytest.raises(
        CorpusError,
        match=r"pipeline\.json: no such file \(cannot read it\); the corpus is damaged: re-run `moglow prepare",
    ):
        corpus.pipeline
    (tmp_path / "pipeline.json").write_text("{not json")
    with pytest.raises(CorpusError, match=r"pipeline\.json: not valid JSON"):
        Corpus.load(tmp_path).pipeline
    (tmp_path / "pipeline.json").write_text('{"format_version": 1}')
    with pytest.raises(CorpusError, match=r"pipeline\.json: .*'config'"):
        Corpus.load(tmp_path).pipeline
    files = manifest["files"]
    for damage in ({"files": []}, {"segments": [{"file": "arrays/a.npz"}]}, {"files": None}):
        (tmp_path / "manifest.json").write_text(json.dumps({**manifest, **damage}))
        with pytest.raises(CorpusError, match=r"manifest\.json: a field is missing or malformed"):
            Corpus.load(tmp_path)
    del manifest["files"]
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(CorpusError, match=r"manifest\.json: .*'files'"):
        Corpus.load(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({**manifest, "files": files}))
    path = tmp_path / "arrays" / "a.npz"
    path.write_bytes(b"\0" * path.stat().st_size)  # same size, not a zip
    with pytest.raises(CorpusError, match=r"a\.npz: cannot be read"):
        Corpus.load(tmp_path)


def test_describe_a_damaged_manifest_is_a_corpus_error(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"format_version": FORMAT_VERSION, "fps": 20.0}))
    with pytest.raises(CorpusError, match=r"manifest\.json: a field is missing or malformed"):
        describe_corpus(tmp_path)


def _folder(root, name: str, files: dict[str, str]):
    """A folder `root/name` holding `files` {relative path: text}."""
    folder = root / name
    folder.mkdir(parents=True)
    for rel, text in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)
    return folder


RUN_CONFIG = json.dumps({"train": {"preset": "tiny"}, "model": {}, "corpus": "/data/my-corpus"})
NOT_CORPORA = {  # name: (files, what the message must say)
    "takes": (
        {"a.bvh": "", "a.wav": "", "b.bvh": ""},
        r"takes is a folder of takes \(2 BVH and 1 WAV files\), not a corpus: prepare a corpus from it "
        r"\(moglow prepare \S*takes\)",
    ),
    "split-takes": ({"motion/a.bvh": "", "audio/a.wav": "", "audio/b.wav": ""}, r"a folder of takes \(1 BVH and 2 WAV"),
    "started-run": (
        {"config.json": RUN_CONFIG, "logs/metrics.csv": "step\n"},
        r"a moglow training run, not a corpus.*saved no checkpoint yet; its corpus is /data/my-corpus",
    ),
    "run": (
        {"config.json": RUN_CONFIG, "best.pt": "", "last.pt": "", "resume.pt": ""},
        r"a moglow training run, not a corpus.*inspect or synthesize its best\.pt "
        r"\(`moglow inspect \S*run/best\.pt`",
    ),
    "synthesis": (
        {"settings.json": "{}", "sample_000.bvh": "", "sample_001.bvh": "", "features.npz": ""},
        r"a synthesis output \(settings\.json, 2 sample BVH files\), not a corpus: .*moglow inspect "
        r"\S*synthesis/sample_000\.bvh",
    ),
    "motion-only": (
        {"a.bvh": "", "b.bvh": ""},
        r"motion-only is not a moglow corpus \(no manifest\.json; it holds a\.bvh, b\.bvh\)",
    ),
    "other": (
        {"notes.txt": "", "sub/x": ""},
        r"other is not a moglow corpus \(no manifest\.json; it holds notes\.txt, sub/\); give a folder "
        r"written by moglow prepare \(its `out`\)",
    ),
}


def test_a_folder_that_is_not_a_corpus_is_named_for_what_it_is(tmp_path):
    for name, (files, message) in NOT_CORPORA.items():
        folder = _folder(tmp_path, name, files)
        with pytest.raises(CorpusError, match=message) as error:
            Corpus.load(folder)
        assert "incomplete" not in str(error.value) and "interrupted" not in str(error.value), name
        assert f"`out={folder}`" not in str(error.value), name  # never: write a corpus into it
        with pytest.raises(CorpusError, match=message):
            describe_corpus(folder)


def test_only_an_interrupted_preparation_is_called_incomplete(tmp_path):
    empty = _folder(tmp_path, "empty", {})
    with pytest.raises(
        CorpusError,
        match=rf"{empty} is empty, not a moglow corpus; make one with moglow prepare "
        rf"\(`out={empty}`\)",
    ):
        Corpus.load(empty)
    half = _folder(tmp_path, "half", {"pipeline.json": "{}", "arrays/a.phase0.npz": "", "README": ""})
    with pytest.raises(
        CorpusError,
        match=r"manifest\.json is missing: \S*half is an incomplete corpus \(it holds "
        r"arrays/, pipeline\.json but no manifest\.json.*re-run moglow prepare "
        rf"\(`out={half}`\)",
    ):
        Corpus.load(half)
    # What `moglow prepare --out c` leaves when it is killed: a hidden staging folder beside c.
    staging = _folder(tmp_path, ".c.partial-k3x9", {"arrays/a.phase0.npz": ""})
    target = tmp_path / "c"
    fix = rf"re-run moglow prepare \(`out={target}`\)"
    with pytest.raises(
        CorpusError,
        match=rf"{staging} is the temporary folder of an interrupted `moglow prepare`, "
        rf"not a corpus; delete it and {fix}",
    ):
        Corpus.load(staging)
    with pytest.raises(
        CorpusError,
        match=rf"{target}: no such corpus folder; its preparation was interrupted "
        rf"\(it left {staging}\); delete that and {fix}",
    ):
        Corpus.load(target)
    with pytest.raises(
        CorpusError,
        match=rf"{tmp_path / 'd'}: no such corpus folder; make one with "
        rf"moglow prepare \(`out={tmp_path / 'd'}`\)",
    ):
        Corpus.load(tmp_path / "d")
    (tmp_path / "file.txt").write_text("")
    with pytest.raises(CorpusError, match=r"file\.txt is a file, not a corpus folder"):
        Corpus.load(tmp_path / "file.txt")
