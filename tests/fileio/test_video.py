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
