"""A rater's session: the practice videos (stimuli of their own), then every rated stimulus in
the rater's balanced order; where the rater stands is read back from the answers, so a closed tab or a restarted
server resumes at the first stimulus not yet rated."""

from __future__ import annotations

from pathlib import Path

from moglow.errors import ConfigError
from moglow.studio.store import NotFound
from moglow.study.answers import ANSWERS, Answers
from moglow.study.manifest import FORMAT_VERSION, MANIFEST, load_manifest
from moglow.study.order import rater_order


class StudySessions:
    """The raters of the study in `study_dir` (answers in its answers.sqlite)."""

    def __init__(self, study_dir: str | Path):
        self.dir = Path(study_dir)
        self.manifest = load_manifest(self.dir, versions=(FORMAT_VERSION,))
        self.stimuli = {s["id"]: s for s in self.manifest["stimuli"]}  # the rated ones
        self.practice = {s["id"]: s for s in self.manifest.get("practice", [])}
        self.manifest.setdefault("training", [])
        silent = [s["id"] for s in [*self.stimuli.values(), *self.practice.values()] if not s.get("video")]
        if silent:
            raise ConfigError(
                f"{self.dir / MANIFEST}: stimulus {silent[0][:20]!r} names no `video`; make the study again"
            )
        shown = [t for t in self.manifest["training"] if t not in self.practice or t in self.stimuli]
        shown += [t for t in self.practice if t in self.stimuli]
        if shown:
            raise ConfigError(
                f"{self.dir / MANIFEST}: practice video {str(shown[0])[:20]!r} is not one of the practice stimuli "
                "or is also rated; make the study again with `moglow study create`"
            )
        self.answers = Answers(self.dir / ANSWERS)

    def plan(self, rater: str) -> list[tuple[str, str]]:
        """(phase, stimulus id) of everything the rater is shown, in order."""
        number = self.answers.rater_number(rater)
        if number is None:
            raise NotFound(f"rater {rater[:40]!r}: unknown to this study; start again from the study's address")
        main = rater_order(sorted(self.stimuli), number, self.manifest["seed"])
        return [("training", s) for s in self.manifest["training"]] + [("main", s) for s in main]

    def state(self, rater: str) -> dict:
        """{'rater', 'question', 'total', 'done', 'training', 'rated', 'next': {'phase', 'stimulus',
        'video', 'position', 'number'} or None}: total and done count practice and rated videos;
        training is the number of practice videos, rated the number of rated ones; number is the
        next video's place among its phase's (1 = the first practice or the first rated video)."""
        plan = self.plan(rater)
        rated = self.answers.rated(rater)
        todo = [item for item in plan if item not in rated]
        nxt = None
        if todo:
            phase, stimulus = todo[0]
            nxt = {
                "phase": phase,
                "stimulus": stimulus,
                "video": f"stimuli/{stimulus}.mp4",
                "position": plan.index(todo[0]),
                "number": plan.index(todo[0]) + 1 - (len(self.manifest["training"]) if phase == "main" else 0),
            }
        return {
            "rater": rater,
            "question": self.manifest["question"],
            "total": len(plan),
            "done": len(plan) - len(todo),
            "training": len(self.manifest["training"]),
            "rated": len(self.stimuli),
            "next": nxt,
        }

    def rate(self, rater: str, stimulus: str, phase: str, score: int) -> dict:
        """Store the rating of the rater's next stimulus (committed before returning); a repeat
        of a stored rating is ignored. Returns the new state."""
        state = self.state(rater)
        if (phase, stimulus) in self.answers.rated(rater):
            return state
        nxt = state["next"]
        if nxt is None or (nxt["phase"], nxt["stimulus"]) != (phase, stimulus):
            raise ConfigError(
                f"stimulus {str(stimulus)[:20]!r} ({str(phase)[:10]}): not the next one of this rater; reload the page"
            )
        if isinstance(score, bool) or not isinstance(score, int) or not 1 <= score <= 5:
            raise ConfigError(f"score {score!r}: give a whole number from 1 to 5")
        self.answers.add(rater, stimulus, phase, nxt["position"], score)
        return self.state(rater)

    def video(self, stimulus: str) -> Path:
        item = self.stimuli.get(stimulus) or self.practice.get(stimulus)
        if item is None:
            raise NotFound(f"stimulus {stimulus[:20]!r}: no such stimulus in this study")
        return self.dir / item["video"]
