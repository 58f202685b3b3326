"""MP4 encoding with the ffmpeg binary that imageio-ffmpeg ships (no system install needed).

Raw RGBA frames are piped to ffmpeg: H.264 (libx264), yuv420p and +faststart so browsers and
common players play the file; AAC audio from a WAV, padded with silence or trimmed so that
both streams last exactly num_frames / fps seconds. The file is written atomically
(`formats.atomic`): under a temporary name in the output folder, renamed when complete.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from contextlib import ExitStack
from fractions import Fraction
from pathlib import Path

import imageio_ffmpeg

from moglow.errors import WriteError
from moglow.formats.atomic import atomic_path, writing
from moglow.render.output import KEPT

AUDIO_RATE = 48000  # AAC frames of 1024 samples are then ~21 ms, well under a video frame


def frame_rate(fps: float) -> Fraction:
    """fps as the exact rational ffmpeg should use (59.99999988 -> 60, 29.97 -> 30000/1001)."""
    return Fraction(fps).limit_denominator(1001)


class VideoEncoder:
    """Context manager: `with VideoEncoder(...) as enc: enc.write(rgba_bytes)` per frame.

    size is (width, height) in pixels (both even, as yuv420p needs); fps frames per second;
    num_frames the number of frames that will be written (it sets the audio's length).
    """

    def __init__(
        self,
        out_path: str | os.PathLike,
        size: tuple[int, int],
        fps: float,
        num_frames: int,
        wav: str | os.PathLike | None = None,
        crf: int = 20,
        preset: str = "fast",
    ):
        self.out_path = Path(out_path)
        self.size = size
        self.rate = frame_rate(fps)
        self.duration = num_frames / self.rate  # seconds, exact
        self.wav = wav
        self.crf = crf
        self.preset = preset
        self._process: subprocess.Popen | None = None

    def _command(self, tmp: Path) -> list[str]:
        width, height = self.size
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-y",
            "-loglevel",
            "error",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgba",
            "-s",
            f"{width}x{height}",
            "-framerate",
            str(self.rate),
            "-i",
            "pipe:0",
        ]
        if self.wav is not None:
            cmd += [
                "-i",
                str(self.wav),
                "-map",
                "0:v:0",
                "-map",
                "1:a:0",
                "-af",
                "apad",
                "-c:a",
                "aac",
                "-b:a",
                "128k",
                "-ar",
                str(AUDIO_RATE),
            ]
        cmd += [
            "-c:v",
            "libx264",
            "-preset",
            self.preset,
            "-crf",
            str(self.crf),
            "-pix_fmt",
            "yuv420p",
            "-movflags",
            "+faststart",
            "-t",
            f"{float(self.duration):.9f}",
            "-f",
            "mp4",
            str(tmp),
        ]
        return cmd

    def __enter__(self) -> VideoEncoder:
        self._files = ExitStack()
        self._files.enter_context(writing(self.out_path, KEPT.format(name=self.out_path.name)))
        self._tmp = self._files.enter_context(atomic_path(self.out_path))
        self._log = self._files.enter_context(tempfile.TemporaryFile())
        with self._files.pop_all() as files:  # closed here if ffmpeg does not start
            self._process = subprocess.Popen(
                self._command(self._tmp), stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log
            )
            self._files = files.pop_all()
        return self

    def write(self, rgba) -> None:
        """One frame: height * width * 4 bytes (any buffer, e.g. a canvas's buffer_rgba())."""
        try:
            self._process.stdin.write(rgba)
        except BrokenPipeError:
            self._process.wait()
            raise self._failed() from None

    def _failed(self) -> WriteError:
        """The error of an ffmpeg that stopped: a full disk (or quota) shows in its log."""
        return WriteError(
            f"{self.out_path}: cannot be written (ffmpeg: {self._log_text() or 'it stopped'})"
            + KEPT.format(name=self.out_path.name)
        )

    def _log_text(self) -> str:
        self._log.seek(0)
        return self._log.read().decode(errors="replace").strip()[-2000:]

    def __exit__(self, exc_type, exc, tb) -> None:
        """Finish the video; its files (`_files`) close with the outcome: the video renamed into
        place when the block and ffmpeg succeeded, removed otherwise."""
        try:
            if exc_type is None:
                self._process.stdin.close()
                if self._process.wait() != 0:
                    raise self._failed()
            else:
                self._process.kill()
                self._process.wait()
        except BaseException as error:  # ffmpeg failed: the files close with this error
            exc_type, exc, tb = type(error), error, error.__traceback__
            raise
        finally:
            self._close_stdin()
            self._files.__exit__(exc_type, exc, tb)

    def _close_stdin(self) -> None:
        if self._process.stdin and not self._process.stdin.closed:
            try:
                self._process.stdin.close()
            except BrokenPipeError:
                pass
