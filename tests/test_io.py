"""Result files: atomic writes and the solution.npz format."""
import numpy as np
import pytest

from gait_envs.io import atomic_write, read_json, read_solution, write_json, write_solution


def test_failed_write_leaves_old_file_and_no_temp(tmp_path):
    path = tmp_path / "summary.json"
    write_json(path, {"finish_time": 2.79})

    def explode(fh):
        fh.write(b"{partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(path, explode)
    assert read_json(path) == {"finish_time": 2.79}
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


def test_json_converts_numpy_and_nan(tmp_path):
    path = write_json(tmp_path / "a.json", {"x": np.float64(1.5), "v": np.arange(3), "bad": float("nan")})
    assert read_json(path) == {"x": 1.5, "v": [0, 1, 2], "bad": None}


def test_solution_roundtrip_and_shape_checks(tmp_path):
    t = np.linspace(0.0, 1.0, 5)
    qpos, qvel, ctrl = np.ones((5, 7)), np.zeros((5, 7)), np.full((4, 4), 2.0)
    path = write_solution(tmp_path / "solution.npz", t=t, qpos=qpos, qvel=qvel, ctrl=ctrl, timestep=5e-4, model="m.xml")
    sol = read_solution(path)
    assert sol["act"].shape == (5, 0)
    assert np.array_equal(sol["timestep"], np.full(4, 5e-4))
    assert str(sol["model"]) == "m.xml"
    with pytest.raises(ValueError, match="ctrl"):
        write_solution(tmp_path / "bad.npz", t=t, qpos=qpos, qvel=qvel, ctrl=np.ones((5, 4)), timestep=5e-4)
    assert not (tmp_path / "bad.npz").exists()


def test_failed_video_leaves_no_file(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    from gait_envs.video import write_frames

    def frames():
        yield np.zeros((16, 16, 3), dtype=np.uint8)
        raise RuntimeError("renderer lost")

    with pytest.raises(RuntimeError, match="renderer lost"):
        write_frames(tmp_path / "ep.mp4", frames(), fps=10)
    assert list(tmp_path.iterdir()) == []
    path = write_frames(tmp_path / "ok.mp4", [np.zeros((16, 16, 3), dtype=np.uint8)] * 3, fps=10)
    assert [p.name for p in tmp_path.iterdir()] == ["ok.mp4"] and path.stat().st_size > 0
