"""One client's live stream, without the socket: open settings in, audio and style updates in
order, the messages to send out. Its memory stays constant however long it runs."""

from __future__ import annotations

import numpy as np

from moglow.errors import ConfigError
from moglow.serve.frames import PoseDecoder, encode_binary, encode_json, skeleton_message
from moglow.serve.live_style import LiveStyle
from moglow.serve.protocol import OpenRequest, StyleUpdate, pcm_samples
from moglow.synthesis.root_path import RootPath, root_path_of_rows

Message = bytes | dict  # a binary frame, or a JSON object sent as text


def held_root_path(rows: np.ndarray, synthesizer, seconds: float) -> RootPath:
    """A root path of (time, x, z, heading) rows at the model rate, held at its last row up to
    `seconds` (a live stream's length is not known in advance)."""
    path = root_path_of_rows(rows, synthesizer.fps, "the open message's root")
    frames = max(path.num_frames, int(np.ceil(seconds * synthesizer.fps)) + 1)
    hold = np.arange(frames).clip(max=path.num_frames - 1)
    return RootPath(path.source, path.fps, path.positions_xz[hold], path.heading[hold])


class LiveStream:
    """A stream of a Synthesizer for an `OpenRequest`; at most `max_seconds` of audio."""

    def __init__(self, synthesizer, request: OpenRequest, max_seconds: float = 3600.0):
        self.synthesizer, self.request = synthesizer, request
        self.max_seconds = float(max_seconds)
        self.style = LiveStyle(request.style, synthesizer.style_names, synthesizer.percentiles, synthesizer.fps)
        root = None
        if request.root is not None:
            if not synthesizer.given_root:
                raise ConfigError("root: this checkpoint is not an FB-C model (it takes no root path); leave root out")
            root = held_root_path(request.root, synthesizer, self.max_seconds)
        self.stream = synthesizer.stream(style=self.style, root=root, keep=False, **request.stream_options())
        self.decoder = PoseDecoder(synthesizer, root)
        self.seconds = 0.0

    def opening(self) -> dict:
        """The skeleton message."""
        return skeleton_message(self.synthesizer, self.stream.latency_seconds, self.request.frames)

    def audio(self, data: bytes) -> list[Message]:
        """The frames that a binary audio message completes."""
        samples = pcm_samples(data, self.request.encoding)
        self.seconds += len(samples) / self.stream.sample_rate
        if self.seconds > self.max_seconds:
            raise ConfigError(
                f"the stream passed {self.max_seconds:g} s of audio, the server's limit; open a new stream"
            )
        return self._messages(self.stream.push(samples))

    def update_style(self, update: StyleUpdate) -> None:
        """New style values from the next frame on."""
        self.style.update(update.style, self.stream.frames_done, update.ramp_seconds)

    def end(self) -> list[Message]:
        """The last frames and the end message."""
        messages = self._messages(self.stream.flush())
        return [*messages, {"type": "end", "frames": self.decoder.frames_done}]

    def _messages(self, poses: np.ndarray) -> list[Message]:
        start = self.decoder.frames_done
        roots, rotations = self.decoder.decode(poses[0])
        if self.request.frames == "json":
            fps = self.synthesizer.fps
            return [encode_json(start + i, fps, r, q) for i, (r, q) in enumerate(zip(roots, rotations))]
        return [encode_binary(start + i, r, q) for i, (r, q) in enumerate(zip(roots, rotations))]
