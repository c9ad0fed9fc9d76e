"""Videos for people: the lossless one is bit-exact, the preview plays, bad input is refused."""

import numpy as np
import pytest

from pastel_core.errors import ArtifactError
from pastel_core.fileio.video import read_video, write_lossless_video, write_mp4


def test_lossless_video_round_trips_exactly(tmp_path):
    frames = np.random.default_rng(0).integers(0, 256, (7, 23, 31, 3), dtype=np.uint8)  # odd sizes
    write_lossless_video(tmp_path / "v.mkv", frames)
    np.testing.assert_array_equal(read_video(tmp_path / "v.mkv", 23, 31), frames)
    assert read_video(tmp_path / "v.mkv").shape == (7, 24, 32, 3)  # padded to even sizes, black


def test_preview_plays_and_pads_odd_sizes(tmp_path):
    frames = np.full((4, 23, 31, 3), 128, np.uint8)
    write_mp4(tmp_path / "p.mp4", frames)
    back = read_video(tmp_path / "p.mp4")
    assert back.shape == (4, 24, 32, 3)
    assert abs(float(back[:, 4:-4, 4:-4].mean()) - 128) < 8  # lossy: MPEG-4 at its default quality


def test_bad_frames_and_unreadable_files_are_refused(tmp_path):
    with pytest.raises(ArtifactError, match="uint8 frames"):
        write_lossless_video(tmp_path / "v.mkv", np.zeros((2, 4, 4), np.uint8))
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


def test_animated_webp_keeps_every_frame_and_its_timing(tmp_path):
    import io

    from PIL import Image

    from pastel_core.fileio.video import encode_animated_webp

    ramp = np.linspace(0, 255, 5).round().astype(np.uint8)
    frames = np.broadcast_to(ramp[:, None, None, None], (5, 24, 32, 3)).copy()  # one flat grey per frame
    with Image.open(io.BytesIO(encode_animated_webp(frames, fps=20.0))) as movie:
        assert movie.is_animated and movie.n_frames == 5 and movie.size == (32, 24)
        for t in range(5):
            movie.seek(t)
            shown = np.asarray(movie.convert("RGB"))
            assert movie.info["duration"] == 50
            assert abs(float(shown.mean()) - ramp[t]) < 3  # lossy, flat: near exact
    with pytest.raises(ArtifactError, match="uint8 frames"):
        encode_animated_webp(np.zeros((0, 4, 4, 3), np.uint8))
