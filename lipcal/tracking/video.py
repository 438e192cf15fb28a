"""Video in: frames, timestamps and audio from PyAV, streamed.

Frames are decoded one at a time (:func:`iter_frames` is a generator), so a
10-minute 1080p file is read in bounded memory. Every frame carries its
presentation time in seconds from the stream's start, taken from the container's
timestamps: a variable-frame-rate file (a phone's) gets its true times, not
``index / fps``. A display-matrix rotation (a phone held upright) is applied, so
images come out as a viewer sees them. :func:`read_audio` decodes the first audio
track and resamples it to mono float32.

Anything that is not a readable video -- a missing file, random bytes, an empty
file, a file cut off in the middle -- raises :class:`~lipcal.errors.VideoError`
with a one-line message; a file without an audio track raises
:class:`~lipcal.errors.NoAudioError` from :func:`read_audio`.

Examples
--------
>>> import numpy as np, tempfile, os
>>> from lipcal.tracking.video import write_video, probe, iter_frames
>>> path = os.path.join(tempfile.mkdtemp(), "grey.mp4")
>>> frames = (np.full((48, 64, 3), 10 * i, np.uint8) for i in range(15))
>>> write_video(path, frames, fps=30.0)
>>> info = probe(path)
>>> (info.width, info.height, info.n_frames, round(info.fps, 3), info.has_audio)
(64, 48, 15, 30.0, False)
>>> [round(f.t, 4) for f in iter_frames(path)][:3]
[0.0, 0.0333, 0.0667]
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..atomic import atomic_output
from ..errors import NoAudioError, ParameterError, VideoError

__all__ = ["VideoInfo", "Frame", "probe", "iter_frames", "read_audio", "write_video"]

# How many packets probe() looks at to decide whether the frame rate varies.
_VFR_PACKETS = 600


@dataclass(frozen=True)
class VideoInfo:
    """What a video file holds.

    Attributes
    ----------
    path : str
        The file.
    width, height : int
        Frame size as displayed (after rotation), pixels.
    fps : float
        Mean frame rate (frames per second).
    duration : float
        Duration of the video stream (s).
    n_frames : int
        Number of frames (from the container; estimated as ``duration * fps`` when
        the container does not say).
    rotation : int
        Display rotation in degrees counterclockwise (0, 90, 180 or -90), already
        applied by :func:`iter_frames`.
    has_audio : bool
        Whether there is an audio track.
    vfr : bool
        Whether the frame intervals vary (variable frame rate).
    """

    path: str
    width: int
    height: int
    fps: float
    duration: float
    n_frames: int
    rotation: int
    has_audio: bool
    vfr: bool


@dataclass(frozen=True)
class Frame:
    """One decoded frame.

    Attributes
    ----------
    index : int
        Position in decoding order of presentation (0, 1, ...).
    t : float
        Presentation time (s) from the stream's first frame.
    image : ndarray, shape (h, w, 3) uint8 BGR, or (h, w) uint8 when gray
    """

    index: int
    t: float
    image: np.ndarray
    _source: object = field(default=None, repr=False, compare=False)

    def bgr(self):
        """The frame in colour, ``(h, w, 3)`` uint8 BGR (converted on demand from a gray frame)."""
        if self.image.ndim == 3:
            return self.image
        if self._source is None:
            return np.repeat(self.image[..., None], 3, axis=2)
        frame, rotation = self._source
        return _rotate(frame.to_ndarray(format="bgr24"), rotation)

    def rgb(self):
        """The frame in colour, ``(h, w, 3)`` uint8 RGB (what the landmark model takes)."""
        if self.image.ndim == 3:
            return np.ascontiguousarray(self.image[..., ::-1])
        if self._source is None:
            return np.repeat(self.image[..., None], 3, axis=2)
        frame, rotation = self._source
        return _rotate(frame.to_ndarray(format="rgb24"), rotation)

    def bgr_crop(self, x0, y0, x1, y1):
        """Colour of the region ``[y0:y1, x0:x1]`` only, ``(h, w, 3)`` uint8 BGR.

        For a gray frame of a 4:2:0 video this converts just the region from the
        decoded planes (a fraction of the cost of :meth:`bgr` on a large frame).
        """
        h, w = self.image.shape[:2]
        x0, y0 = max(0, int(x0)), max(0, int(y0))
        x1, y1 = min(w, int(x1)), min(h, int(y1))
        if x1 <= x0 or y1 <= y0:
            return np.zeros((0, 0, 3), np.uint8)
        if self.image.ndim == 3 or self._source is None:
            return self.bgr()[y0:y1, x0:x1]
        frame, rotation = self._source
        if rotation or frame.format.name not in ("yuv420p", "yuvj420p"):
            return self.bgr()[y0:y1, x0:x1]
        import cv2

        X0, Y0 = x0 - x0 % 2, y0 - y0 % 2
        X1, Y1 = min(w, x1 + x1 % 2), min(h, y1 + y1 % 2)
        # Straight from the decoder's planes (no copy of the whole frame): Y, then U and V at half size.
        Y = _plane(frame, 0)[Y0:Y1, X0:X1]
        U, V = _plane(frame, 1), _plane(frame, 2)
        Uc = np.repeat(np.repeat(U[Y0 // 2:(Y1 + 1) // 2, X0 // 2:(X1 + 1) // 2], 2, 0), 2, 1)[:Y1 - Y0, :X1 - X0]
        Vc = np.repeat(np.repeat(V[Y0 // 2:(Y1 + 1) // 2, X0 // 2:(X1 + 1) // 2], 2, 0), 2, 1)[:Y1 - Y0, :X1 - X0]
        ycc = np.dstack([Y, Vc, Uc]).astype(np.float32)
        if frame.format.name == "yuv420p":  # limited range (16-235, 16-240) to full range
            ycc[..., 0] = (ycc[..., 0] - 16.0) * (255.0 / 219.0)
            ycc[..., 1:] = (ycc[..., 1:] - 128.0) * (255.0 / 224.0) + 128.0
        ycc = np.clip(ycc + 0.5, 0, 255).astype(np.uint8)
        bgr = cv2.cvtColor(ycc, cv2.COLOR_YCrCb2BGR)
        return bgr[y0 - Y0:y0 - Y0 + (y1 - y0), x0 - X0:x0 - X0 + (x1 - x0)]


def _plane(frame, i):
    """Plane ``i`` of a decoded PyAV frame as a 2-D uint8 view (rows trimmed to the plane's width)."""
    pl = frame.planes[i]
    return np.frombuffer(pl, np.uint8).reshape(-1, pl.line_size)[:pl.height, :pl.width]


def _open(path):
    import av

    p = Path(path)
    if not p.is_file():
        raise VideoError(f"{path}: no such file")
    if p.stat().st_size == 0:
        raise VideoError(f"{path}: the file is empty, not a video; copy or export the video again")
    try:
        container = av.open(str(p), "r")
    except (av.error.FFmpegError, OSError, UnicodeDecodeError) as exc:
        raise VideoError(f"{path}: not a readable video ({_reason(exc)}); "
                         "give an MP4/MOV/MKV/AVI file that a video player opens") from None
    return container


def _reason(exc):
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _video_stream(container, path):
    if not container.streams.video:
        container.close()
        raise VideoError(f"{path}: has no video track")
    fmt = container.format.name
    if (fmt.endswith("_pipe") and fmt != "gif_pipe") or fmt == "image2":   # FFmpeg reads images by content
        container.close()
        raise VideoError(f"{path}: is a still image ({fmt.replace('_pipe', '').upper()}), not a video; "
                         "give a video of the speaker talking")
    stream = container.streams.video[0]
    _check_complete(container, stream, path)
    return stream


def _check_complete(container, stream, path):
    """Raise VideoError when the container's index points past the end of the file."""
    try:
        entries = stream.index_entries
        n = len(entries)
        if n == 0:
            return
        end = max(entries[i].pos + entries[i].size for i in range(max(0, n - 64), n))
    except (AttributeError, TypeError, ValueError):
        return
    size = os.path.getsize(path)
    if end > size:
        container.close()
        raise VideoError(f"{path}: truncated video (the index needs {end} bytes, the file has {size}); "
                         "copy or export the file again")


def _rotation_of(frame):
    try:
        r = frame.rotation
    except (AttributeError, ValueError):
        return 0
    return int(round((r or 0) / 90.0)) * 90 % 360 if r else 0


def _rotate(image, rotation):
    k = (rotation // 90) % 4
    return np.ascontiguousarray(np.rot90(image, k)) if k else image


def probe(path):
    """Read a video's size, frame rate, duration, rotation and tracks.

    Looks at the container's headers, the first few hundred packets (for the
    frame-rate check) and the first frame (for the rotation); decodes nothing else.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    VideoInfo

    Raises
    ------
    VideoError
        The file is missing, empty, not a video or damaged.
    """
    import av

    container = _open(path)
    try:
        stream = _video_stream(container, path)
        tb = stream.time_base or Fraction(1, 90000)
        # Frame intervals from the packets' presentation times (demuxing only).
        pts = []
        try:
            for packet in container.demux(stream):
                if packet.pts is not None:
                    pts.append(packet.pts)
                if len(pts) >= _VFR_PACKETS:
                    break
        except av.error.FFmpegError as exc:
            raise VideoError(f"{path}: damaged video ({_reason(exc)})") from None
        if not pts:
            raise VideoError(f"{path}: the video track holds no frames (empty or cut off)")
        pts = np.sort(np.asarray(pts, dtype=np.float64))
        steps = np.diff(pts) * float(tb)
        vfr = bool(steps.size >= 2 and np.median(steps) > 0
                   and (steps.max() - steps.min()) > 0.1 * np.median(steps)
                   and (steps.max() - steps.min()) > 2 * float(tb))
        rate = stream.average_rate or stream.guessed_rate or stream.base_rate
        if stream.duration is not None:
            duration = float(stream.duration * tb)
        elif container.duration is not None:
            duration = container.duration / 1e6
        else:
            duration = float((pts[-1] - pts[0]) * tb)
        if rate:
            fps = float(rate)
        elif duration > 0 and pts.size > 1:
            fps = (pts.size - 1) / float((pts[-1] - pts[0]) * tb)
        else:
            raise VideoError(f"{path}: cannot tell the frame rate of the video")
        n_frames = int(stream.frames) if stream.frames else int(round(duration * fps))
        rotation = 0
        container.seek(0)
        try:
            for frame in container.decode(stream):
                rotation = _rotation_of(frame)
                break
        except av.error.FFmpegError as exc:
            raise VideoError(f"{path}: damaged video, the first frame does not decode ({_reason(exc)})") from None
        width, height = stream.codec_context.width, stream.codec_context.height
        if rotation in (90, 270):
            width, height = height, width
        return VideoInfo(path=str(path), width=int(width), height=int(height), fps=fps,
                         duration=duration, n_frames=n_frames,
                         rotation=-90 if rotation == 270 else rotation,
                         has_audio=bool(container.streams.audio), vfr=vfr)
    finally:
        container.close()


def iter_frames(path, *, gray=False, start=0, stop=None, threads=True):
    """Decode a video's frames one at a time, with their presentation times.

    Parameters
    ----------
    path : str or Path
    gray : bool, optional
        Yield ``(h, w)`` uint8 luma instead of ``(h, w, 3)`` BGR (the cheapest to
        decode); :meth:`Frame.bgr` still gives the colour image of such a frame.
    start : int, optional
        The first frame to yield: the frames before it are decoded (their timestamps
        set the clock) but neither converted nor yielded, so that indices and times are
        those of a read from the first frame.
    stop : int, optional
        Stop before the frame of this index (after this many frames from the first).
    threads : bool, optional
        Let FFmpeg decode with several threads (default True).

    Yields
    ------
    Frame
        ``index`` counts from 0 in presentation order; ``t`` (s) comes from the
        frame's timestamp relative to the first frame, so it is right for
        variable-frame-rate files.

    Raises
    ------
    VideoError
        Not a video, no frames, or the data stops decoding part way (a truncated
        file): the error says after which frame.
    """
    import av

    if stop is not None and (not isinstance(stop, (int, np.integer)) or stop < 0):
        raise ParameterError(f"stop must be a non-negative integer, got {stop!r}")
    if not isinstance(start, (int, np.integer)) or start < 0:
        raise ParameterError(f"start must be a non-negative integer, got {start!r}")
    container = _open(path)
    try:
        stream = _video_stream(container, path)
        if threads:
            stream.thread_type = "AUTO"
        fmt = "gray" if gray else "bgr24"
        tb = float(stream.time_base or Fraction(1, 90000))
        fps = float(stream.average_rate or stream.guessed_rate or 30)
        t0 = None
        last_t = -np.inf
        index = 0
        try:
            for frame in container.decode(stream):
                if stop is not None and index >= stop:
                    break
                ts = frame.pts if frame.pts is not None else frame.dts
                if ts is None:
                    t = (last_t + 1.0 / fps) if index else 0.0
                else:
                    if t0 is None:
                        t0 = ts
                    t = (ts - t0) * tb
                if t <= last_t:  # repeated or missing timestamps: keep time increasing
                    t = last_t + 1.0 / fps
                last_t = t
                if index < start:
                    index += 1
                    continue
                image = frame.to_ndarray(format=fmt)
                rotation = _rotation_of(frame)
                if rotation:
                    image = _rotate(image, rotation)
                yield Frame(index=index, t=float(t), image=image,
                            _source=(frame, rotation) if gray else None)
                index += 1
        except av.error.FFmpegError as exc:
            raise VideoError(f"{path}: damaged or truncated video, decoding stopped after "
                             f"{index} frames ({_reason(exc)})") from None
        if index == 0 and stop != 0:
            raise VideoError(f"{path}: the video track holds no decodable frames (empty or cut off)")
        if start and index <= start and (stop is None or stop > start):
            raise VideoError(f"{path}: the video has {index} frames, none from frame {start} on")
    finally:
        container.close()


def read_audio(path, *, sr=16000, mono=True):
    """Decode a file's first audio track as mono float32 at ``sr`` Hz.

    Parameters
    ----------
    path : str or Path
        A video or audio file.
    sr : int, optional
        Sample rate to resample to (Hz), default 16000.
    mono : bool, optional
        Mix the channels down (default); ``False`` keeps them, ``(n, channels)``.

    Sample 0 is at the video's first frame (``t = 0`` of :func:`iter_frames`):
    when the audio track starts later or earlier than the video, the samples are
    padded with silence or trimmed so that times agree.

    Returns
    -------
    samples : ndarray, shape (n,) (or (n, channels) with ``mono=False``), float32
        In [-1, 1].
    sr : int
        The sample rate of ``samples``.

    Raises
    ------
    NoAudioError
        The file has no audio track.
    VideoError
        The file is not readable media, or its audio is damaged.
    """
    import av

    if not isinstance(sr, (int, np.integer)) or not 1000 <= sr <= 384000:
        raise ParameterError(f"sr must be an integer sample rate in [1000, 384000] Hz, got {sr!r}")
    container = _open(path)
    try:
        if not container.streams.audio:
            raise NoAudioError(f"{path}: has no audio track")
        stream = container.streams.audio[0]
        offset = _audio_offset(container, stream)
        layout = "mono" if mono else stream.layout.name
        n_ch = 1 if mono else max(1, len(stream.layout.channels))
        resampler = av.AudioResampler(format="flt", layout=layout, rate=int(sr))
        chunks = []
        try:
            for frame in container.decode(stream):
                for out in resampler.resample(frame):
                    chunks.append(out.to_ndarray().reshape(-1, n_ch))
            for out in resampler.resample(None):
                chunks.append(out.to_ndarray().reshape(-1, n_ch))
        except av.error.FFmpegError as exc:
            raise VideoError(f"{path}: damaged audio track ({_reason(exc)})") from None
    finally:
        container.close()
    samples = np.concatenate(chunks).astype(np.float32) if chunks else np.zeros((0, n_ch), np.float32)
    if samples.size == 0:
        raise NoAudioError(f"{path}: the audio track holds no samples")
    # Put sample 0 at the video's first frame (t = 0 of iter_frames).
    shift = int(round(offset * sr))
    if shift > 0:
        samples = np.concatenate([np.zeros((shift, n_ch), np.float32), samples])
    elif shift < 0:
        samples = samples[-shift:]
    return (samples[:, 0] if mono else samples), int(sr)


def _audio_offset(container, audio_stream):
    """Start of the audio track minus start of the video track (s); 0 when unknown."""
    def start(stream):
        if stream.start_time is None or stream.time_base is None:
            return None
        return float(stream.start_time * stream.time_base)

    a = start(audio_stream)
    v = start(container.streams.video[0]) if container.streams.video else None
    return 0.0 if a is None or v is None else a - v


def write_video(path, frames, *, fps, crf=20):
    """Encode BGR frames to an H.264 MP4 atomically (temp file beside, then rename).

    Parameters
    ----------
    path : str or Path
        Output file (``.mp4``); its folder must exist.
    frames : iterable of ndarray (h, w, 3) uint8 BGR
        All of one size; consumed one at a time.
    fps : float
        Frame rate.
    crf : int, optional
        x264 quality (lower is better; 0 is lossless).

    Raises
    ------
    ParameterError
        No frames, frames of differing sizes, or a bad folder.
    """
    import av

    path = Path(path)
    if not (np.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps must be positive, got {fps!r}")
    with atomic_output(path, suffix=path.suffix or ".mp4") as tmp:
        container = av.open(tmp, "w", format="mp4")
        try:
            stream = None
            n = 0
            for image in frames:
                image = np.asarray(image)
                if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
                    raise ParameterError(f"frames must be (h, w, 3) uint8 BGR, got {image.shape} {image.dtype}")
                if stream is None:
                    h, w = image.shape[:2]
                    stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
                    stream.width, stream.height = w + (w % 2), h + (h % 2)
                    stream.pix_fmt = "yuv420p"
                    stream.options = {"crf": str(int(crf)), "preset": "veryfast"}
                if image.shape[:2] != (h, w):
                    raise ParameterError(f"frame {n} is {image.shape[1]}x{image.shape[0]}, the first was {w}x{h}")
                if w % 2 or h % 2:
                    image = np.pad(image, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
                for packet in stream.encode(av.VideoFrame.from_ndarray(image, format="bgr24")):
                    container.mux(packet)
                n += 1
            if stream is None:
                raise ParameterError("write_video got no frames")
            for packet in stream.encode():
                container.mux(packet)
        except BaseException:
            try:
                container.close()
            except Exception:  # the original error is the one worth seeing
                pass
            raise
        container.close()  # writes the trailer: a failure here must not be renamed into place
