"""Videos for people: H.264 MP4 (yuv420p, ``+faststart``: what a browser's
``<video>`` plays, written by the static FFmpeg of the ``imageio-ffmpeg``
wheel, since OpenCV's wheels carry no H.264 encoder), lossless FFV1 in
Matroska (exact frames, tested by a round trip). The pipeline itself reads
the store's arrays, never these.

The MP4s are reproducible: x264 is deterministic for a given build and
settings, and ``-fflags +bitexact`` with no metadata keeps the muxer from
writing a creation time or an encoder version.
"""

import struct
import subprocess
import tempfile
import zlib
from pathlib import Path

import cv2
import numpy as np

from pastel_core.errors import ArtifactError

#: x264's constant-rate factor: visually lossless on rendered frames, a few hundred kB a minute at 480p.
H264_CRF = 18


def write_mp4(path: Path, frames_rgb: np.ndarray, fps: float = 10.0) -> None:
    """Write ``[L, H, W, 3]`` uint8 RGB frames as H.264 (libx264, yuv420p, ``+faststart``); odd sizes are padded
    by one black pixel (4:2:0 chroma needs even ones)."""
    frames = _even(path, frames_rgb)
    from imageio_ffmpeg import get_ffmpeg_exe

    _, height, width, _ = frames.shape
    command = [get_ffmpeg_exe(), "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24",
               "-s", f"{width}x{height}", "-r", f"{fps:g}", "-i", "-", "-c:v", "libx264", "-preset", "medium",
               "-crf", str(H264_CRF), "-pix_fmt", "yuv420p", "-threads", "1", "-movflags", "+faststart",
               "-map_metadata", "-1", "-fflags", "+bitexact", "-flags:v", "+bitexact", "-f", "mp4", str(path)]
    done = subprocess.run(command, input=np.ascontiguousarray(frames).tobytes(), capture_output=True, check=False)
    if done.returncode != 0:
        raise ArtifactError(path, f"FFmpeg ({command[0]}) could not write H.264: "
                                  f"{done.stderr.decode(errors='replace').strip()[-300:]}")


def _even(path: Path, frames_rgb: np.ndarray) -> np.ndarray:
    """The frames, padded by one black row or column where the height or width is odd."""
    frames_rgb = np.asarray(frames_rgb)
    if frames_rgb.ndim != 4 or frames_rgb.shape[-1] != 3 or frames_rgb.dtype != np.uint8 or not len(frames_rgb):
        raise ArtifactError(path, f"expected uint8 frames [L, H, W, 3], L >= 1, got {frames_rgb.dtype} "
                                  f"{frames_rgb.shape}")
    _, height, width, _ = frames_rgb.shape
    return np.pad(frames_rgb, ((0, 0), (0, height % 2), (0, width % 2), (0, 0)))


def write_lossless_video(path: Path, frames_rgb: np.ndarray, fps: float = 10.0) -> None:
    """Write ``[L, H, W, 3]`` uint8 RGB frames as FFV1 in Matroska (``.mkv``), bit-exact; odd sizes
    are padded by one black pixel (the encoder drops an odd last row or column)."""
    _write(path, frames_rgb, fps, "FFV1")
    _reproducible_mkv(path)


def encode_mp4(frames_rgb: np.ndarray, fps: float = 10.0) -> bytes:
    """The bytes of ``write_mp4``'s file (``+faststart`` rewrites the file, so FFmpeg needs a real one)."""
    with tempfile.TemporaryDirectory(prefix="pastel-mp4-") as tmp:
        write_mp4(Path(tmp) / "video.mp4", frames_rgb, fps)
        return (Path(tmp) / "video.mp4").read_bytes()


# Matroska (EBML) element IDs: the masters walked, the random UIDs FFmpeg writes, CRC-32.
_MASTERS = {0x18538067, 0x1549A966, 0x1654AE6B, 0xAE, 0x1254C367, 0x7373, 0x63C0, 0x114D9B74, 0x4DBB}
_UIDS = {0x73A4, 0x73C5, 0x63C5}  # SegmentUID, TrackUID, TagTrackUID
_CRC32 = 0xBF


def _vint(data: bytes | bytearray, at: int, keep_marker: bool) -> tuple[int, int]:
    """(value, length) of the EBML variable-length integer at ``at``."""
    first = data[at]
    length = 8 - first.bit_length() + 1
    value = first if keep_marker else first & (0xFF >> length)
    for b in data[at + 1:at + length]:
        value = (value << 8) | b
    return value, length


def _elements(data: bytearray, start: int, end: int):
    """(id, payload start, payload end) of the elements in ``data[start:end]``."""
    at = start
    while at < end:
        eid, n_id = _vint(data, at, keep_marker=True)
        size, n_size = _vint(data, at + n_id, keep_marker=False)
        payload = at + n_id + n_size
        stop = min(end, payload + size) if size != (1 << (7 * n_size)) - 1 else end  # unknown size
        yield eid, payload, stop
        at = stop


def _reproducible_mkv(path: Path) -> None:
    """Make equal frames give equal bytes: FFmpeg's Matroska muxer writes random UIDs (segment, track
    and the tags' track reference) and CRC-32s over them, so two runs of a job would store different
    files. Each distinct UID becomes its index (1, 2, ...; a tag still names its track), and every
    CRC-32 is recomputed (Matroska: CRC of the parent's data after the CRC element, little-endian).
    OpenCV exposes no ``-fflags +bitexact``."""
    data = bytearray(Path(path).read_bytes())
    renamed: dict[bytes, int] = {}
    crcs: list[tuple[int, int, int]] = []  # (crc payload, data start, parent end), innermost last

    def walk(start: int, end: int) -> None:
        for eid, lo, hi in _elements(data, start, end):
            if eid in _UIDS:
                value = renamed.setdefault(bytes(data[lo:hi]), len(renamed) + 1)
                data[lo:hi] = value.to_bytes(hi - lo, "big")
            elif eid == _CRC32 and hi - lo == 4:
                crcs.append((lo, hi, end))
            elif eid in _MASTERS:
                walk(lo, hi)

    walk(0, len(data))
    for lo, hi, end in reversed(crcs):  # inner elements first: an outer CRC covers them
        data[lo:hi] = struct.pack("<I", zlib.crc32(bytes(data[hi:end])))
    Path(path).write_bytes(bytes(data))


def read_video(path: Path, height: int | None = None, width: int | None = None) -> np.ndarray:
    """All frames of a video as ``[L, H, W, 3]`` uint8 RGB, cropped to ``height x width`` when given."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ArtifactError(path, "OpenCV cannot open this video")
    frames = []
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            frames.append(frame[..., ::-1])
    finally:
        cap.release()
    if not frames:
        raise ArtifactError(path, "the video has no decodable frame")
    return np.stack(frames)[:, :height, :width]


def _write(path: Path, frames_rgb: np.ndarray, fps: float, fourcc: str) -> None:
    """Write frames through OpenCV's FFmpeg, padded to even sizes (FFV1 drops an odd last row or column)."""
    frames = _even(path, frames_rgb)
    _, height, width, _ = frames.shape
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (width, height))
    if not writer.isOpened():
        raise ArtifactError(path, f"OpenCV cannot open a {fourcc} writer here")
    try:
        for frame in frames:
            writer.write(np.ascontiguousarray(frame[..., ::-1]))
    finally:
        writer.release()
