"""Frames to files: mp4 (H.264 through imageio and the ffmpeg of the imageio-ffmpeg wheel) and GIF streamed
frame by frame (:class:`VideoFile`: the file holds what is written, the process none of the earlier frames), and
PNG stills.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path

import numpy as np

from ..checks import number
from ..errors import OutputError, ScenarioError
from .scene import check_size
from .tiles import frame_times, iter_frames

VIDEO_SUFFIXES = (".mp4", ".gif")


class _GifWriter:
    """A GIF written frame by frame (Pillow's GIF blocks), so that it holds two frames, never the clip: the first
    frame whole, each later one only the rectangle that changed, each on a 255-colour palette of its own (fast
    octree quantization) whose 256th entry is transparent, which the pixels that did not change take (they
    compress to little); a frame equal to the one before lengthens that one. Frame k ends at k·1000/fps ms rounded
    to the GIF's centiseconds, so that the clip lasts what it should."""

    CLEAR = 255  # the palette index of "unchanged: show the frame before"

    def __init__(self, path: Path, fps: float):
        from PIL import GifImagePlugin, Image

        self._gif, self._image = GifImagePlugin, Image
        self._file = open(path, "wb")
        self._frame_ms = 1000.0 / fps
        self._count = 0  # frames appended
        self._previous = None  # the last frame appended (RGB)
        self._pending = None  # (P image, offset, first frame index, local palette): written once its duration is known

    def _palette_image(self, rgb: np.ndarray, unchanged: np.ndarray | None = None):
        """rgb on its own palette of CLEAR colours; pixels where ``unchanged`` is set take the index CLEAR."""
        image = self._image.fromarray(np.ascontiguousarray(rgb)).quantize(self.CLEAR,
                                                                          method=self._image.Quantize.FASTOCTREE)
        if unchanged is not None and unchanged.any():
            indices = np.asarray(image).copy()
            indices[unchanged] = self.CLEAR
            palette = image.getpalette()
            image = self._image.fromarray(indices, mode="P")
            image.putpalette(palette + [0, 0, 0] * (256 - len(palette) // 3))
        return image

    def append(self, image: np.ndarray) -> None:
        image = np.asarray(image, dtype=np.uint8)[..., :3]
        if self._previous is None:
            first = self._palette_image(image)
            header, _ = self._gif.getheader(first, None, {"loop": 0, "duration": self._frame_ms})
            self._file.write(b"".join(header))
            self._file.flush()
            self._pending = (first, (0, 0), 0, False)
        else:
            changed = np.any(image != self._previous, axis=2)
            if changed.any():
                rows, cols = np.flatnonzero(changed.any(axis=1)), np.flatnonzero(changed.any(axis=0))
                box = np.s_[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
                self._flush()
                self._pending = (self._palette_image(image[box], ~changed[box]), (int(cols[0]), int(rows[0])),
                                 self._count, True)
        self._previous = image.copy()
        self._count += 1

    def _flush(self) -> None:
        """Write the pending frame, which lasts until the frame now appended (self._count)."""
        if self._pending is None:
            return
        image, offset, since, local = self._pending
        centiseconds = round(self._count * self._frame_ms / 10) - round(since * self._frame_ms / 10)
        params = {"duration": 10 * max(1, centiseconds)}
        if local:  # its own palette, CLEAR transparent, drawn over the frame before (disposal 1: keep it)
            params.update(include_color_table=True, transparency=self.CLEAR, disposal=1)
        self._file.write(b"".join(self._gif.getdata(image, offset, **params)))
        self._file.flush()  # on disk now: the process holds no written frame
        self._pending = None

    def close(self) -> None:
        try:
            self._flush()
            self._file.write(b";")
        finally:
            self._file.close()


class _Mp4Writer:
    def __init__(self, path: Path, fps: float):
        import imageio.v2 as iio2

        self._writer = iio2.get_writer(path, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                       pixelformat="yuv420p", quality=7, macro_block_size=1,
                                       ffmpeg_log_level="error", output_params=["-preset", "veryfast"])

    def append(self, image: np.ndarray) -> None:
        self._writer.append_data(image)

    def close(self) -> None:
        self._writer.close()


class VideoFile:
    """A video being written: frames go to the encoder as they come (an mp4 or a GIF holds none of the earlier
    ones in memory), into a hidden partial file that ``close()`` renames to ``path`` once the encoder
    has finished it. A write that fails is an OutputError naming the file, and nothing is left behind."""

    def __init__(self, path: Path, fps: float):
        self.path = Path(path)
        self.partial = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.frames = 0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = self._guard(lambda: (_GifWriter if self.path.suffix.lower() == ".gif" else _Mp4Writer)(
            self.partial, float(fps)))

    def _guard(self, write):
        try:
            return write()
        except (OSError, RuntimeError, ValueError) as err:  # imageio and its ffmpeg pipe report write failures so
            self.abort()
            raise OutputError(f"cannot write {self.path}: writing the video failed "
                              f"({str(err).splitlines()[0] if str(err) else type(err).__name__})") from None

    def append(self, image: np.ndarray) -> None:
        self._guard(lambda: self._writer.append(image))
        self.frames += 1

    def close(self) -> Path:
        """Finish the file (the encoder writes its end here: a full disk shows now, if not before)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            self._guard(writer.close)
            self._guard(lambda: os.replace(self.partial, self.path))
        return self.path

    def abort(self) -> None:
        """Drop the partial file (an error, or an interrupt)."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.close()
            except (OSError, RuntimeError, ValueError):
                pass
        self.partial.unlink(missing_ok=True)


def ffmpeg_available() -> tuple[bool, str]:
    """Whether imageio can write mp4 (the ffmpeg of the imageio-ffmpeg wheel), and why not."""
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError) as err:
        return False, str(err).splitlines()[0] if str(err) else type(err).__name__
    return True, ""


def check_out_path(out_path, suffixes=VIDEO_SUFFIXES) -> Path:
    """``out_path`` as a Path if it ends in one of ``suffixes``, else ScenarioError."""
    path = Path(out_path)
    if path.suffix.lower() not in suffixes:
        raise ScenarioError(f"{out_path}: expected a file name ending in {' or '.join(suffixes)}")
    if path.is_dir():
        raise ScenarioError(f"{out_path}: is a directory; expected a file name ending in {' or '.join(suffixes)}")
    return path


def render_video(runs, out_path, fps=30, speed=1.0, width=640, height=480, camera="auto",
                 trail_seconds=3.0, progress=None) -> Path:
    """Write the runs as a video (tiled in lockstep for several runs); returns the path written.

    One frame every ``speed / fps`` s of simulated time (:func:`frame_times`). ``out_path``
    ends in .mp4 (H.264 through imageio and the ffmpeg of the imageio-ffmpeg wheel) or .gif;
    without ffmpeg an .mp4 request falls back to a GIF beside it (the returned path says
    which). ``progress(done, total)`` is called after each frame.
    """
    path = check_out_path(out_path, VIDEO_SUFFIXES)
    runs = list(runs)
    times = frame_times(runs, fps, speed)
    width, height = check_size(width, height)
    if path.suffix.lower() == ".mp4":
        ok, _ = ffmpeg_available()
        if ok and (width % 2 or height % 2):
            raise ScenarioError(f"width, height: an mp4 (yuv420p) needs even sizes, got {width}x{height}")
        if not ok:
            path = path.with_suffix(".gif")
    frames = iter_frames(runs, times, width, height, camera, trail_seconds)
    first = next(frames)  # GL and camera errors before a file is opened
    video = VideoFile(path, float(fps))
    try:
        for k, image in enumerate(itertools.chain([first], frames)):
            video.append(image)
            if progress is not None:
                progress(k + 1, len(times))
        video.close()
    finally:
        frames.close()
        video.abort()  # after close(): nothing to drop
    return path


def render_still(runs, out_path, time_s, width=640, height=480, camera="auto", trail_seconds=3.0) -> Path:
    """Write one PNG: the (tiled) frame at simulated time ``time_s``, as in the video; returns the path."""
    import imageio.v3 as iio

    path = check_out_path(out_path, (".png",))
    runs = list(runs)
    time_s = number("time_s", time_s)
    frames = iter_frames(runs, [time_s], width, height, camera, trail_seconds)
    try:
        image = next(frames)
    finally:
        frames.close()
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, image)
    return path
