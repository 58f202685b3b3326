"""The `moglow` command line: argument parsing only; each command calls one package function.

User errors (MoglowError) are printed without a traceback and exit with status 2.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import warnings
from pathlib import Path

import moglow
from moglow.errors import ConfigError, MoglowError
from moglow.folderlock import secondary_rank
from moglow.training.config import CONFIG_KEYS, MODELS

PRESET_NAMES = [
    "tiny",
    "cpu-small",
    "cpu-small-live",
    "preferred",
    "paper",
    "paper-full-body",
]  # moglow.training.presets.PRESETS


def _inspect(args: argparse.Namespace) -> None:
    from moglow.describe import describe_path

    print(describe_path(Path(args.path)))


def _convert(args: argparse.Namespace) -> None:
    from moglow.motion.convert import convert_bvh

    joints = args.joints
    if joints is not None and "," in joints:
        joints = [j.strip() for j in joints.split(",") if j.strip()]
    convert_bvh(Path(args.input), Path(args.output), fps=args.fps, joints=joints)
    print(f"wrote {args.output}")


def _export(args: argparse.Namespace) -> None:
    from moglow.export.commands import export_file

    print(f"wrote {export_file(Path(args.take), Path(args.out), mesh=args.mesh, units=args.units)}")


def _retarget(args: argparse.Namespace) -> None:
    from moglow.export.commands import retarget_file

    print(f"wrote {retarget_file(Path(args.take), Path(args.to), Path(args.out), map=args.map, mesh=args.mesh)}")


def _prepare(args: argparse.Namespace) -> None:
    from moglow.audio import SpeechFeatureConfig
    from moglow.audio.augment import SpeechAugmentConfig
    from moglow.data.prepare import prepare_corpus
    from moglow.style import DEFAULT_CHANNELS

    out = prepare_corpus(
        Path(args.data_dir),
        Path(args.out),
        preset=args.preset,
        split=args.split,
        max_mismatch_seconds=args.max_mismatch,
        style=list(DEFAULT_CHANNELS) + args.style_channel,
        fps=args.fps,
        speech=SpeechFeatureConfig.from_settings(args.speech, args.fps) if args.speech else None,
        augment=SpeechAugmentConfig.from_settings(args.augment),
        metadata=args.metadata,
    )
    print(f"corpus written to {out}")


def _train(args: argparse.Namespace) -> None:
    from moglow.training.train import train

    style = [s.strip() for s in args.style.split(",") if s.strip()] if args.style else []
    best = train(
        Path(args.corpus),
        Path(args.out),
        preset=args.preset,
        style=style,
        overrides=args.set,
        resume=args.resume,
        root_control=args.root_control,
        model=args.model,
    )
    if not secondary_rank():  # the other processes of a multi-process run say nothing
        print(f"best checkpoint: {best}")


def _parse_style(items: list[str]) -> dict[str, str]:
    style: dict[str, str] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise ConfigError(f"--style {item!r}: expected NAME=VALUE, NAME=PCT% or NAME=curve.csv")
        if name.strip() in style:
            raise ConfigError(f"--style {item!r}: {name.strip()} is given twice; give each style channel once")
        style[name.strip()] = value.strip()
    return style


def _parse_formats(text: str) -> tuple[str, ...]:
    formats = tuple(f.strip().lower().lstrip(".") for f in text.split(",") if f.strip())
    if not formats:
        raise ConfigError(f"--format {text!r}: give a comma-separated list of bvh, glb, gltf, fbx (e.g. bvh,glb)")
    return formats


def _synthesize(args: argparse.Namespace) -> None:
    from moglow.synthesis import synthesize_to_dir

    paths = synthesize_to_dir(
        Path(args.checkpoint),
        Path(args.speech),
        Path(args.out),
        samples=args.samples,
        seed=args.seed,
        temperature=args.temperature,
        style=_parse_style(args.style),
        root=args.root,
        fps=args.fps,
        device=args.device,
        quantize=args.quantize,
        formats=_parse_formats(args.format),
    )
    for p in paths:
        print(f"wrote {p}")


def _render(args: argparse.Namespace) -> None:
    from moglow.render import render_files

    bvhs = [Path(args.motion)] + [Path(p) for p in args.compare]
    labels = args.labels.split(",") if args.labels else None
    views = ("front", "three-quarter") if args.three_quarter else ("front",)
    render_files(bvhs, Path(args.out), wav=Path(args.wav) if args.wav else None, labels=labels, views=views)
    print(f"wrote {args.out}")


def _evaluate(args: argparse.Namespace) -> None:
    from moglow.evaluation import evaluate

    out = evaluate(
        [Path(p) for p in args.generated],
        [Path(p) for p in args.reference],
        Path(args.out),
        speech=args.speech,
        checkpoint=args.checkpoint,
        corpus=args.corpus,
        fps=args.fps,
        fgd_encoder=args.fgd_encoder,
        command=" ".join(["moglow", *sys.argv[1:]]) if sys.argv[1:2] == ["evaluate"] else None,
    )
    print(f"report written to {out} ({out / 'report.md'})")


def _experiment(args: argparse.Namespace) -> None:
    from moglow.experiment import run_experiment

    systems = [s.strip() for s in args.systems.split(",") if s.strip()] if args.systems else None
    report = run_experiment(
        Path(args.corpus),
        Path(args.out),
        Path(args.data),
        preset=args.preset,
        systems=systems,
        variants=args.variant,
        samples=args.samples,
        seed=args.seed,
        overrides=args.set,
        folds=args.folds,
        seeds=args.seeds,
        speech=args.speech,
        jobs=args.jobs,
    )
    print(f"experiment report: {report}")


def _studio(args: argparse.Namespace) -> None:
    try:
        from moglow.studio import run_studio
    except ModuleNotFoundError as e:
        raise ConfigError(f"moglow studio needs the Python package {e.name}: pip install 'moglow[studio]'") from None
    run_studio(
        args.checkpoints,
        port=args.port,
        host=args.host,
        workdir=args.workdir,
        token=args.token,
        max_jobs=args.max_jobs,
        max_jobs_per_client=args.max_jobs_per_client,
    )


def _serve(args: argparse.Namespace) -> None:
    try:
        from moglow.serve.server import run_serve
    except ModuleNotFoundError as e:
        raise ConfigError(f"moglow serve needs the Python package {e.name}: pip install 'moglow[serve]'") from None
    run_serve(
        args.checkpoints,
        port=args.port,
        host=args.host,
        threads=args.threads,
        quantize=args.quantize,
        max_streams=args.max_streams,
        max_streams_per_client=args.max_streams_per_client,
        token=args.token,
    )


def _study(args: argparse.Namespace) -> None:
    if args.action == "create":
        from moglow.study import create_study
        from moglow.study.create import parse_systems

        path = create_study(
            Path(args.study_dir),
            parse_systems(args.systems),
            Path(args.speech),
            args.question,
            args.bottom_line,
            args.bottom_line_count,
            args.mismatched,
            args.clip_seconds,
            args.segments,
            args.training,
            args.seed,
        )
        print(f"study written to {path.parent} ({path}); serve it with `moglow study serve {args.study_dir}`")
    elif args.action == "serve":
        try:
            from moglow.study.serve import run_study_server
        except ModuleNotFoundError as e:
            raise ConfigError(
                f"moglow study serve needs the Python package {e.name}: pip install 'moglow[studio]'"
            ) from None
        run_study_server(
            Path(args.study_dir),
            port=args.port,
            host=args.host,
            public_url=args.public_url,
            raters_per_address=args.raters_per_address,
        )
    else:
        from moglow.study import analyse_study

        print(f"analysis written to {analyse_study(Path(args.study_dir), threshold=args.threshold)}")


def _demo(args: argparse.Namespace) -> None:
    from moglow.demo import run_demo

    run_demo(Path(args.out), quick=args.quick, data=Path(args.data))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="moglow", description="Speech-driven, style-controllable gesture synthesis (MoGlow)."
    )
    parser.add_argument("--version", action="version", version=f"moglow {moglow.__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser(
        "inspect", help="what is in a BVH, WAV or checkpoint, or a corpus, run, synthesis or takes folder"
    )
    p.add_argument(
        "path", help="FILE.bvh, FILE.wav, CHECKPOINT.pt, or a corpus, training run, synthesis output or takes folder"
    )
    p.set_defaults(run=_inspect)

    p = sub.add_parser("convert", help="resample a BVH and/or keep a subset of its joints")
    p.add_argument("input", help="IN.bvh")
    p.add_argument("output", help="OUT.bvh")
    p.add_argument("--fps", type=float, default=None, help="target frame rate (default: keep)")
    p.add_argument("--joints", default=None, help="preset (upper-body, full-body) or comma-separated names")
    p.set_defaults(run=_convert)

    p = sub.add_parser("prepare", help="turn BVH+WAV takes into a training corpus")
    p.add_argument("data_dir", help="folder of BVH/WAV pairs (or motion/ and audio/ subfolders)")
    p.add_argument("--out", required=True, help="corpus folder to write")
    p.add_argument("--preset", default="upper-body", choices=["upper-body", "full-body"])
    p.add_argument("--split", default=None, help="e.g. test=TAKE:90-130,val=TAKE:70-90 (seconds)")
    p.add_argument("--max-mismatch", type=float, default=1.0, help="seconds of audio/motion length mismatch to trim")
    p.add_argument("--fps", type=float, default=20.0, help="model frame rate")
    p.add_argument(
        "--style-channel",
        action="append",
        default=[],
        metavar="NAME=csv:COLUMN|NAME=constant:FIELD",
        help="an extra style channel from per-take CSVs or the metadata file",
    )
    p.add_argument("--metadata", default=None, help="per-take constants (default: DATA_DIR/metadata.json or .csv)")
    p.add_argument(
        "--speech",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a speech feature setting (SpeechFeatureConfig), e.g. prosody=true, onset=true, log_mel=false, num_mels=8",
    )
    p.add_argument(
        "--augment",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="augmented copies of the training speech (SpeechAugmentConfig), e.g. copies=2, speed=0.05, noise_db=null",
    )
    p.set_defaults(run=_prepare)

    p = sub.add_parser("train", help="train a MoGlow model on a corpus")
    p.add_argument("corpus", help="corpus folder from `moglow prepare`")
    p.add_argument("--out", required=True, help="run folder (checkpoints, logs, config)")
    p.add_argument(
        "--preset",
        default=None,
        choices=PRESET_NAMES,
        help="model and schedule sizes (default: cpu-small; a resumed run keeps its own)",
    )
    p.add_argument("--style", default="", help="style channels, e.g. height or height,speed,radius,symmetry")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a training config field, e.g. max_steps=2000 (preset and style have their own flags)",
    )
    p.add_argument(
        "--root-control",
        action="store_true",
        help="full body: the root motion is an input and synthesis follows a given path (FB-C)",
    )
    p.add_argument("--resume", action="store_true", help="carry on from the run's last checkpoint")
    p.add_argument(
        "--model",
        default=None,
        choices=list(MODELS),
        help="moglow (default), or a baseline of the paper: lstm, cvae, arp (speech only, no --style)",
    )
    p.set_defaults(run=_train)

    p = sub.add_parser("synthesize", help="sample gestures for a speech WAV")
    p.add_argument("checkpoint", help="checkpoint from `moglow train`")
    p.add_argument("speech", help="SPEECH.wav")
    p.add_argument("--out", required=True, help="output folder (one BVH per sample, .npz, settings JSON)")
    p.add_argument("--samples", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--temperature",
        type=float,
        default=1.0,
        help="scales the prior's standard deviation (times the checkpoint's calibrated sampling scale)",
    )
    p.add_argument("--style", action="append", default=[], metavar="NAME=VALUE|NAME=PCT%|NAME=curve.csv")
    p.add_argument(
        "--root",
        default=None,
        help="FB-C models: the root path to follow (CSV of time,x,z,heading, or a reference BVH)",
    )
    p.add_argument("--fps", type=float, default=None, help="output frame rate (default: the model's)")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    p.add_argument("--quantize", action="store_true", help="int8 dynamic quantisation of the conditioners (CPU)")
    p.add_argument(
        "--format",
        default="bvh",
        help="files per sample, e.g. bvh,glb (bvh is always written; glb/gltf/fbx beside it, fbx through Blender)",
    )
    p.set_defaults(run=_synthesize)

    p = sub.add_parser("export", help="a BVH take as glTF 2.0 (.glb/.gltf) or FBX (through Blender) for engines")
    p.add_argument("take", help="TAKE.bvh")
    p.add_argument("out", help="OUT.glb, OUT.gltf or OUT.fbx")
    p.add_argument(
        "--mesh", default="capsules", choices=["capsules", "none"], help="a skinned capsule figure, or bones only"
    )
    p.add_argument(
        "--units", default=None, choices=["m", "cm", "mm", "inches"], help="the BVH's length unit (default: guessed)"
    )
    p.set_defaults(run=_export)

    p = sub.add_parser("retarget", help="a BVH take's motion on another skeleton (BVH or glTF)")
    p.add_argument("take", help="TAKE.bvh")
    p.add_argument("--to", required=True, help="TARGET.bvh, TARGET.glb or TARGET.gltf: the skeleton to move")
    p.add_argument("--out", required=True, help="OUT.bvh, OUT.glb, OUT.gltf or OUT.fbx")
    p.add_argument(
        "--map", default=None, help='MAP.json: {"SOURCE_JOINT": "TARGET_JOINT", ...} instead of the built-in name maps'
    )
    p.add_argument("--mesh", default="capsules", choices=["capsules", "none"], help="for glTF/FBX output")
    p.set_defaults(run=_retarget)

    p = sub.add_parser("render", help="render BVH motion to an MP4 with sound")
    p.add_argument("motion", help="MOTION.bvh")
    p.add_argument("--wav", default=None, help="speech to mux in")
    p.add_argument("--out", required=True, help="CLIP.mp4")
    p.add_argument("--compare", nargs="*", default=[], help="more BVHs laid side by side")
    p.add_argument("--labels", default=None, help="comma-separated panel labels")
    p.add_argument("--three-quarter", action="store_true", help="add a 3/4 view")
    p.set_defaults(run=_render)

    p = sub.add_parser(
        "evaluate", help="metrics of generated motion against held-out truth: report.json, report.md, plots"
    )
    p.add_argument(
        "generated", nargs="+", help="folders (one per system or style level) or BVH files of generated takes"
    )
    p.add_argument("--reference", nargs="+", required=True, help="held-out truth: BVH files or folders")
    p.add_argument("--out", required=True, help="report folder to write (new or empty)")
    p.add_argument("--speech", default=None, help="WAV or folder of WAVs named like the takes (beat consistency)")
    p.add_argument("--corpus", default=None, help="corpus of the takes: FGD (and the NLL with --checkpoint)")
    p.add_argument("--checkpoint", default=None, help="flow checkpoint: held-out NLL next to the bottom lines")
    p.add_argument("--fps", type=float, default=20.0, help="common frame rate of the kinematic metrics")
    p.add_argument("--fgd-encoder", default=None, help="FGD encoder file (default: cached by corpus fingerprint)")
    p.set_defaults(run=_evaluate)

    p = sub.add_parser("experiment", help="the paper's study: train, sample and evaluate every system on a corpus")
    p.add_argument("corpus", help="corpus folder from `moglow prepare` (with a test split)")
    p.add_argument(
        "--data", required=True, help="the takes folder the corpus was prepared from (test speech and truth)"
    )
    p.add_argument("--out", required=True, help="experiment folder (runs, samples, evaluation, report.md); resumes")
    p.add_argument("--preset", default="cpu-small", choices=PRESET_NAMES, help="training preset of every system")
    p.add_argument("--systems", default=None, help="comma-separated subset, e.g. MG,MG-H (default: all)")
    p.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="NAME=BASE:KEY=VALUE,...",
        help="also a system BASE trained with these settings, e.g. MG-D=MG:flow_speech=none,train_dynamics=false",
    )
    p.add_argument("--samples", type=int, default=5, help="samples per system and style level")
    p.add_argument("--seed", type=int, default=0, help="the first seed: seed index i trains and samples with SEED + i")
    p.add_argument(
        "--folds", type=int, default=1, help="contiguous cross-validation folds over the takes (1: the corpus's split)"
    )
    p.add_argument("--seeds", type=int, default=1, help="training seeds per system and fold")
    p.add_argument("--speech", default=None, metavar="WAV_DIR", help="held-out speakers' WAVs every system samples too")
    p.add_argument(
        "--jobs", type=int, default=1, help="runs (fold, seed) side by side, each with its share of the cores"
    )
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="training config override for every system"
    )
    p.set_defaults(run=_experiment)

    p = sub.add_parser(
        "studio", help="the browser app: pick a model, upload speech, set style, generate and compare takes"
    )
    p.add_argument("checkpoints", nargs="*", help="checkpoints to offer (default: the .pt files in --workdir)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--host", default="127.0.0.1", help="interface to serve on (default 127.0.0.1: this machine only)")
    p.add_argument(
        "--workdir", default="moglow-studio", help="folder for uploads and generations (nothing is overwritten)"
    )
    p.add_argument(
        "--token",
        default=None,
        help="the token every request must present (default: $MOGLOW_TOKEN, else generated when --host is not "
        "loopback; on loopback none unless given)",
    )
    p.add_argument("--max-jobs", type=int, default=32, help="jobs waiting or running in all; more get 429")
    p.add_argument("--max-jobs-per-client", type=int, default=4, help="of them from one client address")
    p.set_defaults(run=_studio)

    p = sub.add_parser("serve", help="live gestures over a WebSocket for engines and browsers (docs/serve.md)")
    p.add_argument("checkpoints", nargs="+", help="checkpoints to offer (a client names one by id m0, file or stem)")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--host", default="127.0.0.1", help="interface to serve on (default 127.0.0.1: this machine only)")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default: torch's)")
    p.add_argument("--quantize", action="store_true", help="int8 dynamic quantisation of the conditioners (CPU)")
    p.add_argument("--max-streams", type=int, default=16, help="streams at once; more are refused (close code 1013)")
    p.add_argument("--max-streams-per-client", type=int, default=4, help="of them from one client address")
    p.add_argument(
        "--token",
        default=None,
        help="the token every request must present (default: $MOGLOW_TOKEN, else generated when --host is not "
        "loopback; on loopback none unless given)",
    )
    p.set_defaults(run=_serve)

    p = sub.add_parser("study", help="perceptual rating studies: make stimuli, serve the rating page, analyse (Fig. 3)")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    a = actions.add_parser("create", help="cut and render the stimuli of every system and write study.json")
    a.add_argument("study_dir", help="new or empty study folder")
    a.add_argument(
        "--systems",
        nargs="+",
        required=True,
        metavar="NAME=TAKES_DIR",
        help="BVH takes named like the WAVs, or `moglow synthesize` folders of them",
    )
    a.add_argument("--speech", required=True, help="folder of the speech WAVs the takes were made for")
    a.add_argument(
        "--question",
        default="human-likeness",
        help="human-likeness, appropriateness, or your own question ending in '?'",
    )
    a.add_argument(
        "--bottom-line",
        action="append",
        default=[],
        metavar="NAME=EARLY.pt|frozen|jittered",
        help="bottom-line stimuli: a system's early checkpoint (the paper's), a frozen pose or a jittered take; repeatable",
    )
    a.add_argument("--bottom-line-count", type=int, default=2, help="segments given each bottom line")
    a.add_argument(
        "--mismatched", default=None, metavar="SYSTEM", help="add MM: this system's motion with other segments' speech"
    )
    a.add_argument("--clip-seconds", type=float, default=10.0, help="length of each stimulus")
    a.add_argument("--segments", type=int, default=None, help="use at most this many segments (default: all)")
    a.add_argument("--training", type=int, default=2, help="practice stimuli shown before the rated ones")
    a.add_argument("--seed", type=int, default=0)
    a = actions.add_parser("serve", help="the rating page for raters (answers in STUDY_DIR/answers.sqlite)")
    a.add_argument("study_dir")
    a.add_argument("--port", type=int, default=8000)
    a.add_argument("--host", default="127.0.0.1", help="interface to serve on (default 127.0.0.1: this machine only)")
    a.add_argument(
        "--public-url",
        default=None,
        metavar="https://HOST/PREFIX/",
        help="the address raters open through a reverse proxy (printed, its origin and host allowed, its prefix served)",
    )
    a.add_argument(
        "--raters-per-address",
        type=int,
        default=20,
        help="new rater sessions per client address and hour (429 past it)",
    )
    a = actions.add_parser("analyse", help="screen raters, per-condition means, ANOVA, Tukey HSD, Figure 3")
    a.add_argument("study_dir")
    a.add_argument("--threshold", type=int, default=3, help="exclude raters scoring any bottom line above this")
    p.set_defaults(run=_study)

    p = sub.add_parser("demo", help="the whole pipeline on the sample corpus")
    p.add_argument("--out", default="demo-output", help="folder for the corpus, run, samples and videos")
    p.add_argument(
        "--quick",
        action="store_true",
        help="train 120 steps (about 2 minutes on 2 CPU cores) instead of until the held-out NLL stops improving",
    )
    p.add_argument("--data", default="../shared/data", help="the sample data folder")
    p.set_defaults(run=_demo)
    return parser


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    return f"warning: {message}\n"


# The library names its arguments and config keys in backticks (`out=run`, `resume=True`, `lr`);
# the command line says them by their flags. Library argument -> flag, where one exists:
FLAGS = {
    name: "--" + name.replace("_", "-")
    for name in (
        "bottom_line_count clip_seconds checkpoint corpus device fgd_encoder fps host joints labels metadata "
        "folds format map mesh mismatched model out port preset quantize question reference resume root root_control samples seed seeds "
        "temperature speech split style systems to token training units wav workdir public_url"
    ).split()
} | {
    "bottom_lines": "--bottom-line",
    "data_dir": "--data",
    "max_mismatch_seconds": "--max-mismatch",
    "max_segments": "--segments",
    "overrides": "--set",
    "question_name": "--question",
    "speech_dir": "--speech",
}
SWITCHES = {"resume", "root_control", "quantize"}  # flags that take no value
REFERENCE = re.compile(r"`([a-z_]+)(?:=([^`]*))?`")


def _flag(match: re.Match) -> str:
    name, value = match[1], match[2]
    if name in FLAGS:
        return FLAGS[name] if name in SWITCHES or value is None else f"{FLAGS[name]} {value}"
    if name in CONFIG_KEYS:
        return f"--set {name}={'...' if value is None else value}"
    return match[0]


def error_message(error: MoglowError) -> str:
    """A library error as the command line says it: each argument or config key the message names
    in backticks becomes its flag (`out=run` -> --out run, `resume=True` -> --resume, `lr` ->
    --set lr=...); an error whose `field` the message does not name gets its flag in parentheses."""
    text = REFERENCE.sub(_flag, str(error))
    named = {m[1] for m in REFERENCE.finditer(str(error))}
    if error.field in FLAGS and error.field not in named:
        text += f" ({FLAGS[error.field]})"
    return text


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    warnings.formatwarning = _one_line_warning
    try:
        args.run(args)
    except MoglowError as e:
        print(f"moglow {args.command}: error: {error_message(e)}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader went away, e.g. `moglow inspect X | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print(f"moglow {args.command}: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
