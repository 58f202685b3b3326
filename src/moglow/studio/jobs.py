"""A first-in first-out queue of studio jobs (generations, videos) run by one worker thread,
so the server stays responsive and concurrent requests wait their turn, reporting their place.
The queue is bounded: at most `max_per_client` unfinished jobs per client address and
`max_jobs` in all; a job past either is refused (TooBusy: 429 with Retry-After)."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from moglow.access import TooBusy
from moglow.errors import MoglowError
from moglow.studio.store import new_id

log = logging.getLogger("moglow.studio")


@dataclass(eq=False)
class Job:
    """One queued piece of work. run(job) returns the result (a JSON-able dict) and may set
    job.progress (0..1); status: queued, running, done or failed (error: the message)."""

    kind: str
    run: Callable[[Job], dict]
    id: str = field(default_factory=new_id)
    status: str = "queued"
    progress: float = 0.0
    result: dict | None = None
    error: str | None = None
    client: str = ""


MAX_JOBS = 32
MAX_JOBS_PER_CLIENT = 4


class JobQueue:
    """Jobs run one at a time in submission order by a worker thread (started by `start`);
    unfinished (queued or running) jobs: at most max_per_client per client, max_jobs in all."""

    def __init__(self, max_jobs: int = MAX_JOBS, max_per_client: int = MAX_JOBS_PER_CLIENT):
        self.max_jobs, self.max_per_client = max_jobs, max_per_client
        self._seconds: deque[float] = deque([10.0], maxlen=8)  # recent jobs' durations, for Retry-After
        self.jobs: dict[str, Job] = {}
        self._waiting: deque[Job] = deque()
        self._ready = threading.Condition()
        self._thread: threading.Thread | None = None
        self._stopping = False

    def submit(self, kind: str, run: Callable[[Job], dict], client: str = "") -> Job:
        """Queue a job of `client` (its address); TooBusy when a limit is reached."""
        job = Job(kind, run, client=client)
        with self._ready:
            unfinished = [j for j in self.jobs.values() if j.status in ("queued", "running")]
            mine = [j for j in unfinished if j.client == client]
            each = sum(self._seconds) / len(self._seconds)
            if len(mine) >= self.max_per_client:
                wait = max(1, math.ceil(each * (1 + min(self._ahead(j) for j in mine))))
                raise TooBusy(
                    f"this client has {len(mine)} jobs waiting or running, its limit; try again when one is done "
                    f"(in about {wait} s)",
                    wait,
                )
            if len(unfinished) >= self.max_jobs:
                wait = max(1, math.ceil(each))
                raise TooBusy(
                    f"the studio holds {len(unfinished)} jobs waiting or running, its limit; try again in about {wait} s",
                    wait,
                )
            self.jobs[job.id] = job
            self._waiting.append(job)
            self._ready.notify()
        return job

    def place(self, job: Job) -> int:
        """Jobs ahead of a queued one (0: it runs next), 0 for the others."""
        with self._ready:
            return self._ahead(job)

    def _ahead(self, job: Job) -> int:
        ahead = list(self._waiting).index(job) if job in self._waiting else 0
        running = any(j.status == "running" for j in self.jobs.values())
        return ahead + (running and job.status == "queued")

    def status(self, job: Job) -> dict:
        return {
            "id": job.id,
            "kind": job.kind,
            "status": job.status,
            "place": self.place(job),
            "progress": round(job.progress, 3),
            "result": job.result,
            "error": job.error,
        }

    def start(self) -> None:
        """Start the worker thread (once)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._work, name="moglow-studio-worker", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Let the worker finish its job and end."""
        with self._ready:
            self._stopping = True
            self._ready.notify()
        if self._thread is not None:
            self._thread.join()

    def _work(self) -> None:
        while True:
            with self._ready:
                while not self._waiting and not self._stopping:
                    self._ready.wait()
                if self._stopping:
                    return
                job = self._waiting.popleft()
                job.status = "running"
            start = time.monotonic()
            try:
                job.result = job.run(job)
                job.progress, job.status = 1.0, "done"
            except MoglowError as e:
                job.error, job.status = str(e), "failed"
            except Exception:  # a bug: logged here in full, never sent to the browser
                log.exception("studio job %s (%s) failed", job.id, job.kind)
                job.error, job.status = "internal error; the server's terminal shows the details", "failed"
            with self._ready:
                self._seconds.append(time.monotonic() - start)
