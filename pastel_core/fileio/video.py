"""Videos for people: MP4 previews (OpenCV's MPEG-4 Part 2 encoder, lossy),
lossless FFV1 in Matroska (exact frames, tested by a round trip) and animated
WebP for web pages (browsers play no MPEG-4 Part 2 and OpenCV's wheels carry
no H.264 encoder; an animated WebP plays in an ``<img>`` everywhere). The
pipeline itself reads the store's arrays, never these."""

import io
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from pastel_core.errors import ArtifactError


def write_mp4(path: Path, frames_rgb: np.ndarray, fps: float = 10.0) -> None:
    """Write ``[L, H, W, 3]`` uint8 RGB frames; odd sizes are padded by one black pixel."""
    _write(path, frames_rgb, fps, "mp4v")


def write_lossless_video(path: Path, frames_rgb: np.ndarray, fps: float = 10.0) -> None:
    """Write ``[L, H, W, 3]`` uint8 RGB frames as FFV1 in Matroska (``.mkv``), bit-exact; odd sizes
    are padded by one black pixel (the encoder drops an odd last row or column)."""
    _write(path, frames_rgb, fps, "FFV1")
    _reproducible_mkv(path)


def encode_animated_webp(frames_rgb: np.ndarray, fps: float = 10.0, quality: int = 80) -> bytes:
    """``[L, H, W, 3]`` uint8 RGB frames as a looping animated WebP (lossy at ``quality``, Pillow's libwebp)."""
    frames_rgb = np.asarray(frames_rgb)
    if frames_rgb.ndim != 4 or frames_rgb.shape[-1] != 3 or frames_rgb.dtype != np.uint8 or not len(frames_rgb):
        raise ArtifactError("<memory>", f"expected uint8 frames [L, H, W, 3], L >= 1, got {frames_rgb.dtype} "
                                        f"{frames_rgb.shape}")
    images = [Image.fromarray(np.ascontiguousarray(f)) for f in frames_rgb]
    buf = io.BytesIO()
    images[0].save(buf, format="WEBP", save_all=True, append_images=images[1:], duration=round(1000 / fps),
                   loop=0, quality=quality, method=4)
    return buf.getvalue()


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
    """Write frames, padded to even sizes (MPEG-4 needs them; FFV1 drops an odd last row or column)."""
    frames_rgb = np.asarray(frames_rgb)
    if frames_rgb.ndim != 4 or frames_rgb.shape[-1] != 3 or frames_rgb.dtype != np.uint8:
        raise ArtifactError(path, f"expected uint8 frames [L, H, W, 3], got {frames_rgb.dtype} {frames_rgb.shape}")
    _, height, width, _ = frames_rgb.shape
    out_w, out_h = width + width % 2, height + height % 2
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (out_w, out_h))
    if not writer.isOpened():
        raise ArtifactError(path, f"OpenCV cannot open a {fourcc} writer here")
    try:
        canvas = np.zeros((out_h, out_w, 3), np.uint8)
        for frame in frames_rgb:
            canvas[:height, :width] = frame[..., ::-1]
            writer.write(canvas)
    finally:
        writer.release()
