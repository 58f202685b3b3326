"""moglow study create: the same speech segments for every system, MM, bottom lines, the
manifest, resumed rendering and the user's errors."""

from __future__ import annotations

import numpy as np
import pytest
from media import probe
from study_takes import study_inputs

from moglow.cli import main
from moglow.errors import ConfigError
from moglow.study import create_study
from moglow.study.manifest import load_manifest


def make(tmp_path, **kwargs):
    systems, speech, checkpoint = study_inputs(tmp_path / "in")
    options = dict(
        bottom_lines=[f"OTHER={checkpoint}", "frozen"],
        bottom_line_count=1,
        mismatched="GT",
        clip_seconds=1.5,
        training=2,
        size=(48, 64),
    )
    options.update(kwargs)
    return create_study(tmp_path / "study", systems, speech, **options), systems, speech


def test_create_study(tmp_path):
    path, systems, speech = make(tmp_path)
    manifest = load_manifest(path.parent)
    # 2 WAVs x 2 clips of 1.5 s; one held out for the 2 practice videos (GT's and OTHER's take of it)
    rated = [s["id"] for s in manifest["segments"]]
    (held,) = [s["id"] for s in manifest["practice_segments"]]
    assert sorted(rated + [held]) == ["s00", "s01", "s02", "s03"]
    assert manifest["conditions"] == ["GT", "OTHER", "MM", "BL-OTHER", "BL-frozen"]
    by = {}
    for s in manifest["stimuli"]:
        by.setdefault(s["condition"], []).append(s)
        assert (path.parent / s["video"]).stat().st_size > 0
        assert held not in (s["segment"], s["speech_segment"])  # no rated video shows or plays the practice's
    for name in ("GT", "OTHER", "MM"):
        assert sorted(s["segment"] for s in by[name]) == rated  # same segments
    assert all(s["speech_segment"] != s["segment"] for s in by["MM"])
    assert all(s["speech_segment"] == s["segment"] for s in by["GT"] + by["OTHER"])
    assert len(by["BL-OTHER"]) == len(by["BL-frozen"]) == 1 and all(s["bottom_line"] for s in by["BL-frozen"])
    practice = {p["id"]: p for p in manifest["practice"]}
    assert sorted(manifest["training"]) == sorted(practice) and len(practice) == 2
    assert not set(practice) & {s["id"] for s in manifest["stimuli"]}  # never among the rated stimuli
    assert sorted(p["condition"] for p in practice.values()) == ["GT", "OTHER"]
    assert all(p["segment"] == held and (path.parent / p["video"]).stat().st_size > 0 for p in practice.values())
    assert (path.parent / "speech" / f"{held}.wav").is_file()
    assert manifest["question"]["text"] == "How human-like does the gesture motion appear?"
    video = path.parent / by["GT"][0]["video"]
    facts = probe(video)
    assert facts["frames"] == 90 and facts["audio"] and facts["audio_seconds"] == pytest.approx(1.5, abs=0.05)
    ids = [s["id"] for s in manifest["stimuli"]]
    assert len(set(ids)) == len(ids) and not (tmp_path / "study.partial").exists()
    # the stimulus ids say nothing of the condition: not grouped by system
    order = [s["condition"] for s in sorted(manifest["stimuli"], key=lambda s: s["id"])]
    assert order != sorted(order, key=manifest["conditions"].index)


def test_create_resumes_and_refuses_other_options(tmp_path, monkeypatch):
    from moglow.study import create as module

    calls = []
    real = module.render_video

    def failing(motions, out, **kw):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(out)
        return real(motions, out, **kw)

    monkeypatch.setattr(module, "render_video", failing)
    systems, speech, _ = study_inputs(tmp_path / "in")
    kwargs = dict(clip_seconds=1.5, max_segments=2, size=(48, 64), seed=3)
    with pytest.raises(KeyboardInterrupt):
        create_study(tmp_path / "study", systems, speech, **kwargs)
    made = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "study.partial" / "stimuli").glob("*.mp4")}
    assert len(made) == 3
    with pytest.raises(ConfigError, match="other options"):
        create_study(tmp_path / "study", systems, speech, **{**kwargs, "seed": 4})
    monkeypatch.setattr(module, "render_video", real)
    create_study(tmp_path / "study", systems, speech, **kwargs)
    after = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "study" / "stimuli").glob("*.mp4")}
    # 2 rated segments x 2 systems and 2 practice videos of a segment left over by max_segments
    assert len(after) == 6 and all(after[n] == t for n, t in made.items())  # kept, not rendered again
    manifest = load_manifest(tmp_path / "study")
    assert len(manifest["segments"]) == 2 and len(manifest["practice_segments"]) == 1
    assert manifest["practice_segments"][0] not in manifest["segments"]


def test_every_stimulus_at_one_scale(tmp_path, monkeypatch):
    from moglow.render.video import framing_distance
    from moglow.study import create as module

    seen = []
    monkeypatch.setattr(
        module, "render_video", lambda motions, out, **kw: seen.append((motions[0], kw["min_distance"]))
    )
    systems, speech, _ = study_inputs(tmp_path / "in")
    create_study(
        tmp_path / "study",
        systems,
        speech,
        bottom_lines=["frozen", "jittered"],
        clip_seconds=1.5,
        size=(48, 64),
        bottom_line_count=1,
    )
    motions = [m for m, _ in seen]
    frozen = [m for m in motions if np.ptp(m.rotations, axis=0).max() == 0]
    assert len(frozen) == 1 and len(motions) == 10  # 3 rated segments x 2 systems, 2 practice, frozen, jittered
    jerk = [np.abs(np.diff(m.rotations, 3, axis=0)).mean() for m in motions]
    assert sorted(jerk)[-1] > 5 * sorted(jerk)[-2]  # the jittered take shakes, no other does
    distances = {d for _, d in seen}
    assert len(distances) == 1  # one camera distance for all
    singles = [framing_distance([m], size=(48, 64)) for m, _ in seen]
    # the distance that frames them all, one floor disc included: at least each one's own
    distance = distances.pop()
    assert distance == pytest.approx(framing_distance(motions, size=(48, 64)))
    assert distance >= max(singles) - 1e-9 and min(singles) < max(singles)


def test_create_errors(tmp_path, capsys):
    systems, speech, _ = study_inputs(tmp_path / "in")
    args = [
        "study",
        "create",
        str(tmp_path / "s"),
        "--speech",
        str(speech),
        "--systems",
        f"GT={systems['GT']}",
        f"OTHER={systems['OTHER']}",
    ]
    assert main(args + ["--clip-seconds", "10"]) == 2
    assert "--clip-seconds 10: longer than the shared takes" in capsys.readouterr().err
    assert main(args + ["--question", "nice"]) == 2
    assert "--question nice: use" in capsys.readouterr().err
    assert main(args + ["--bottom-line", "MG=nothere.pt", "--clip-seconds", "1.5"]) == 2
    assert "no such checkpoint" in capsys.readouterr().err
    assert main(args + ["--training", "-1"]) == 2
    assert "0 or more practice videos" in capsys.readouterr().err
    assert main(args + ["--training", "7", "--clip-seconds", "1.5"]) == 2  # 4 segments, all needed for practice
    assert "practice videos need 4 segment(s) of their own, leaving 0 of the 4 to rate" in capsys.readouterr().err
    assert (
        main(["study", "create", str(tmp_path / "s"), "--speech", str(speech), "--systems", f"MM={systems['GT']}"]) == 2
    )
    assert "MM and BL-* name the conditions moglow adds" in capsys.readouterr().err
    (tmp_path / "lonely").mkdir()
    assert (
        main(["study", "create", str(tmp_path / "s"), "--speech", str(speech), "--systems", f"X={tmp_path / 'lonely'}"])
        == 2
    )
    assert "none of its WAVs has a take" in capsys.readouterr().err
    assert not (tmp_path / "s").exists() or not any((tmp_path / "s").iterdir())


def test_a_tampered_settings_file_is_a_clear_error(tmp_path, capsys):
    """A synthesis folder's settings.json nested 100000 deep, or oversized, is refused naming
    the file (exit 2), not a RecursionError or an unbounded read."""
    systems, speech, _ = study_inputs(tmp_path / "in")
    settings = systems["OTHER"] / "settings.json"
    args = ["study", "create", str(tmp_path / "s"), "--speech", str(speech), "--systems", f"GT={systems['GT']}"]
    settings.write_text('{"speech": ' + "[" * 100000 + "]" * 100000 + "}")
    assert main(args + [f"OTHER={systems['OTHER']}"]) == 2
    err = capsys.readouterr().err
    assert str(settings) in err and "nested 100001 levels deep" in err and "Traceback" not in err
    with open(settings, "wb") as f:
        f.truncate(300 * 2**20)  # sparse: never read
    assert main(args + [f"OTHER={systems['OTHER']}"]) == 2
    assert str(settings) in (err := capsys.readouterr().err) and "more than the 256 MiB" in err
