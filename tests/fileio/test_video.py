"""Videos for people: the lossless one is bit-exact, the MP4 is H.264 a browser plays, bad input is refused."""

import numpy as np
import pytest

from pastel_core.errors import ArtifactError
from pastel_core.fileio.video import read_video, write_lossless_video, write_mp4


def test_lossless_video_round_trips_exactly(tmp_path):
    frames = np.random.default_rng(0).integers(0, 256, (7, 23, 31, 3), dtype=np.uint8)  # odd sizes
    write_lossless_video(tmp_path / "v.mkv", frames)
    np.testing.assert_array_equal(read_video(tmp_path / "v.mkv", 23, 31), frames)
    assert read_video(tmp_path / "v.mkv").shape == (7, 24, 32, 3)  # padded to even sizes, black


def _boxes(data: bytes) -> list[str]:
    """The top-level ISO BMFF boxes of an MP4, in file order (ISO/IEC 14496-12: 32-bit size, 4-byte type)."""
    out, at = [], 0
    while at + 8 <= len(data):
        size = int.from_bytes(data[at:at + 4], "big")
        out.append(data[at + 4:at + 8].decode("latin-1"))
        if size == 1:
            size = int.from_bytes(data[at + 8:at + 16], "big")
        at += size if size else len(data)
    return out


def test_mp4_is_h264_yuv420p_with_the_index_first_and_pads_odd_sizes(tmp_path):
    frames = np.full((4, 23, 31, 3), 128, np.uint8)
    frames[:, :, :10] = (200, 40, 90)
    write_mp4(tmp_path / "p.mp4", frames)
    data = (tmp_path / "p.mp4").read_bytes()
    boxes = _boxes(data)
    assert boxes.index("moov") < boxes.index("mdat")  # +faststart: a browser starts before the download ends
    assert b"avc1" in data and b"avcC" in data  # the sample entry of H.264 (ISO/IEC 14496-15)
    back = read_video(tmp_path / "p.mp4")  # OpenCV's own FFmpeg decodes it
    assert back.shape == (4, 24, 32, 3)
    assert abs(float(back[:, 4:-4, 14:-4].mean()) - 128) < 3
    assert np.abs(back[:, 4:-4, 2:8].astype(int) - (200, 40, 90)).mean() < 6  # colours survive 4:2:0


def test_mp4_bytes_depend_only_on_the_frames(tmp_path):
    import time

    frames = np.random.default_rng(1).integers(0, 256, (5, 24, 32, 3), dtype=np.uint8)
    write_mp4(tmp_path / "a.mp4", frames)
    time.sleep(1.1)  # a creation time would differ
    write_mp4(tmp_path / "b.mp4", frames)
    assert (tmp_path / "a.mp4").read_bytes() == (tmp_path / "b.mp4").read_bytes()


def test_bad_frames_and_unreadable_files_are_refused(tmp_path):
    with pytest.raises(ArtifactError, match="uint8 frames"):
        write_lossless_video(tmp_path / "v.mkv", np.zeros((2, 4, 4), np.uint8))
    with pytest.raises(ArtifactError, match="p.mp4.*uint8 frames"):
        write_mp4(tmp_path / "p.mp4", np.zeros((0, 4, 4, 3), np.uint8))
    (tmp_path / "junk.mkv").write_bytes(b"not a video")
    with pytest.raises(ArtifactError, match="junk.mkv"):
        read_video(tmp_path / "junk.mkv")


def test_lossless_video_bytes_depend_only_on_the_frames(tmp_path):
    """FFmpeg's random Matroska UIDs are replaced and the CRC-32s recomputed: a re-run stores the same file."""
    import struct
    import time
    import zlib

    frames = np.random.default_rng(3).integers(0, 256, (4, 23, 31, 3), dtype=np.uint8)
    write_lossless_video(tmp_path / "a.mkv", frames)
    time.sleep(1.1)  # a muxer time stamp would differ too
    write_lossless_video(tmp_path / "b.mkv", frames)
    data = (tmp_path / "a.mkv").read_bytes()
    assert data == (tmp_path / "b.mkv").read_bytes()
    np.testing.assert_array_equal(read_video(tmp_path / "a.mkv", 23, 31), frames)
    info = data.find(bytes.fromhex("1549A966"), 100)  # the Info element (not the SeekHead's reference to it)
    size = data[info + 4] & 0x7F
    payload = data[info + 5:info + 5 + size]
    assert payload[:2] == bytes.fromhex("BF84")
    assert payload[2:6] == struct.pack("<I", zlib.crc32(payload[6:]))  # a valid CRC-32 over the new UID


def test_encode_mp4_is_the_file_write_mp4_writes(tmp_path):
    from pastel_core.fileio.video import encode_mp4

    frames = np.random.default_rng(2).integers(0, 256, (3, 16, 16, 3), dtype=np.uint8)
    write_mp4(tmp_path / "a.mp4", frames, fps=20.0)
    assert encode_mp4(frames, fps=20.0) == (tmp_path / "a.mp4").read_bytes()
