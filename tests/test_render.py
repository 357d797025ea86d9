"""Offscreen rendering (nsb_mujoco.render, `nsb-mujoco render`): videos decode with the expected
frames and sizes, robots appear where the camera projects them, tiles, --from = a fresh run."""

import json
import os

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest

from nsb_mujoco import cli, render
from nsb_mujoco.errors import ScenarioError
from nsb_mujoco.sim.model import ROBOT_COLOURS
from nsb_mujoco.scenario import load_scenario
from nsb_mujoco.sim import simulate

W, H = 160, 120


@pytest.fixture(scope="module")
def case1():
    sc = load_scenario("paper_case1_2d")
    rows = [simulate(sc, c, duration=0.5).row(0) for c in ("irpd_smc", "pd_smc")]
    return sc, rows


def _frames(path):
    return np.stack(list(iio.imiter(path)))


def _project(renderer, points):
    """Pixel (column, row) of world points through the camera MuJoCo rendered with."""
    cam = mujoco.mjv_averageCamera(renderer.scene.camera[0], renderer.scene.camera[1])
    forward, up = np.array(cam.forward, float), np.array(cam.up, float)
    right = np.cross(forward, up)
    rel = np.asarray(points, float) - np.array(cam.pos, float)
    depth = rel @ forward
    x, y = (rel @ right) * cam.frustum_near / depth, (rel @ up) * cam.frustum_near / depth
    half_w = cam.frustum_width or 0.5 * renderer.width / renderer.height * (cam.frustum_top - cam.frustum_bottom)
    col = (x - (cam.frustum_center - half_w)) / (2 * half_w) * renderer.width
    row = (cam.frustum_top - y) / (cam.frustum_top - cam.frustum_bottom) * renderer.height
    return np.stack([col, row], axis=1), depth


def _chroma(rgb):
    rgb = np.asarray(rgb, float)
    return rgb / np.linalg.norm(rgb, axis=-1, keepdims=True)


@pytest.mark.parametrize("name, camera, width, height", [
    ("paper_case1_2d", "auto", 320, 240), ("paper_case2_3d", "auto", 320, 240),
    ("paper_case2_3d", "iso", 640, 480),  # a fixed camera of the scene, far away: robots are small
])
def test_each_robot_has_its_colour_where_the_camera_projects_it(name, camera, width, height):
    sc = load_scenario(name)
    rng = np.random.default_rng(1)
    target = np.zeros(sc.dim)
    q = rng.uniform(-6, 6, size=(sc.n, sc.dim))  # a state no model default could produce
    with render.Renderer(sc, width, height, camera=camera) as r:
        image = r.frame(q, target, sc.obstacle_positions(0.0), 1.0, trail=np.empty((0, sc.n, sc.dim)))
        pix, depth = _project(r, render.drawing.xyz(q))
        fovy = np.radians(r.model.vis.global_.fovy if r.mode != "fixed" else r.model.cam_fovy[r.camera.fixedcamid])
    radius_px = sc.robot_radius / depth / np.tan(fovy / 2) * height / 2
    palette = _chroma(np.vstack([ROBOT_COLOURS[:sc.n, :3], [[0.9, 0.15, 0.15], [1, 1, 1], [0.2, 0.2, 0.2]]]))
    rows, cols = np.mgrid[0:height, 0:width]
    seen = 0
    for i, ((c, rw), rad) in enumerate(zip(pix, radius_px)):
        disc = (cols - c) ** 2 + (rows - rw) ** 2 <= max(1.0, 0.6 * rad) ** 2
        if not (4 <= c < width - 4 and 4 <= rw < height - 4) or rad < 2 or not disc.any():
            continue  # off screen or too small to judge
        nearest = np.argmax(_chroma(image[disc].astype(float) + 1e-6) @ palette.T, axis=1)
        share = np.bincount(nearest, minlength=len(palette))[:sc.n] / disc.sum()
        # a ring edge may cross in front of a robot: its colour must dominate, not fill the disc
        assert np.argmax(share) == i and share[i] >= 0.25, f"robot {i} at {(c, rw)}: colour shares {share}"
        seen += 1
    assert seen >= sc.n - 1


def test_video_decodes_with_expected_frame_count_size_and_motion(tmp_path, case1):
    sc, (row, _) = case1
    runs = [("irpd_smc", sc, row)]
    # t runs 0 … 0.499 s: a frame every 1/20 s of simulated time → t = 0, 0.05, …, 0.45
    mp4 = render.render_video(runs, tmp_path / "a.mp4", fps=20, width=W, height=H)
    frames = _frames(mp4)
    assert frames.shape == (10, H, W, 3)
    below_caption = frames[:, H // 4:].astype(int)  # the caption's time changes anyway; the scene must too
    assert all(np.abs(below_caption[k + 1] - below_caption[k]).mean() > 0.05 for k in range(9))
    gif = render.render_video(runs, tmp_path / "a.gif", fps=20, speed=2.0, width=W, height=H)
    assert _frames(gif).shape == (5, H, W, 3)  # twice as fast: t = 0, 0.1, …, 0.4


def test_tiles_are_the_single_runs_side_by_side_in_lockstep(tmp_path, case1):
    sc, (a, b) = case1
    tiled = render.render_video([("irpd_smc", sc, a), ("pd_smc", sc, b)], tmp_path / "t.mp4", fps=10,
                                width=W, height=H)
    assert _frames(tiled).shape == (5, H, 2 * W, 3)
    # two tiles of one log need one view: each tile is that run rendered alone
    both = iio.imread(render.render_still([("irpd_smc", sc, a), ("pd_smc", sc, a)], tmp_path / "t.png", 0.3,
                                          width=W, height=H))
    left = iio.imread(render.render_still([("irpd_smc", sc, a)], tmp_path / "a.png", 0.3, width=W, height=H))
    right = iio.imread(render.render_still([("pd_smc", sc, a)], tmp_path / "b.png", 0.3, width=W, height=H))
    np.testing.assert_array_equal(both[:, :W], left)
    np.testing.assert_array_equal(both[:, W:], right)
    assert not np.array_equal(left, right)  # the captions name different controllers
    four = iio.imread(render.render_still([("x", sc, a)] * 4, tmp_path / "4.png", 0.3, width=W, height=H))
    assert four.shape == (2 * H, 2 * W, 3)


def _bar_pixels(tile, renderer):
    """The length of the scale bar drawn in a tile's bottom-left box: the longest run of white pixels that starts
    where the bar does (2 paddings from the left; a dark gap follows it, then the label)."""
    h = int(renderer._con.charHeight)
    pad = max(2, h // 5)
    white = np.all(tile[-(h + 2 * pad):, 2 * pad:] == 255, axis=2)
    return max(int(np.argmin(np.append(line, False))) for line in white)


@pytest.mark.parametrize("name", ["paper_case1_2d", "paper_case2_3d"])
def test_tiles_share_one_scale_and_draw_the_same_scale_bar(name):
    """A tile whose formation is spread 3 times wider needs a wider view; the other tile shows the same scale
    (the same 1 m is the same pixels in both, through the camera MuJoCo drew with), not its own closer view."""
    sc = load_scenario(name)
    row = simulate(sc, "irpd_smc", duration=0.3).row(0)
    target = row["target"][:, None, :]
    spread = {**row, "q": target + 3.0 * (row["q"] - target)}
    tiles = render.tiles.Tiles(render.tiles.check_runs([("a", sc, row), ("spread", sc, spread)]), W, H, "auto", 3.0)
    alone = render.tiles.Tiles(render.tiles.check_runs([("a", sc, row)]), W, H, "auto", 3.0)
    try:
        canvas, single = tiles.frame(0.2), alone.frame(0.2)
        per_metre = []
        centre = row["target"][int(render.tiles.step_index(row["t"], np.array([0.2]))[0])]
        for r in tiles.renderers:
            ends = render.drawing.xyz(np.stack([centre, centre + np.eye(sc.dim)[0]]))
            (p0, p1), _ = _project(r, ends)
            per_metre.append(np.linalg.norm(p1 - p0))
        assert per_metre[0] == pytest.approx(per_metre[1], rel=1e-6)
        mpp = [r.metres_per_pixel for r in tiles.renderers]
        assert mpp[0] == pytest.approx(mpp[1], rel=1e-12)
        assert mpp[0] > 1.5 * alone.renderers[0].metres_per_pixel  # the spread tile's view, not its own
        lengths = [r.scale_bar_length() for r in tiles.renderers]
        assert lengths[0] == lengths[1] and lengths[0][1] == round(lengths[0][0] / mpp[0])
        assert 0.1 * W <= lengths[0][1] <= 0.4 * W
        left, right = tiles.renderers
        assert _bar_pixels(canvas[:, :W], left) == _bar_pixels(canvas[:, W:], right) == lengths[0][1]
        assert _bar_pixels(single, alone.renderers[0]) == alone.renderers[0].scale_bar_length()[1]
    finally:
        tiles.close()
        alone.close()


def test_a_gif_is_written_as_its_frames_come_and_decodes_to_them(tmp_path):
    """Each frame reaches the file before the next is rendered (no frame buffered beyond the one whose duration
    is still open); equal frames make one longer frame; the decoded clip is the frames given, for its length."""
    from PIL import Image, ImageSequence

    frames = []
    for k in range(6):
        image = np.full((H, W, 3), 240, np.uint8)
        image[10:30, 10 + 12 * k:30 + 12 * k] = (200, 30, 30)
        image[60:70, :] = (30, 30, 200) if k % 2 else (30, 200, 30)
        frames.append(image)
    frames.insert(3, frames[2].copy())  # a frame equal to the one before
    video = render.VideoFile(tmp_path / "a.gif", fps=10)
    sizes = []
    for image in frames:
        video.append(image)
        sizes.append(video.partial.stat().st_size)
    assert sizes[1] > sizes[0] > 0 and sizes[2] > sizes[1]  # frame k is on disk once frame k + 1 came
    assert sizes[3] == sizes[2] < sizes[4]  # the repeat only lengthens the frame before it
    assert video.close() == tmp_path / "a.gif"
    with Image.open(tmp_path / "a.gif") as gif:
        decoded = [(np.asarray(f.convert("RGB")), f.info["duration"]) for f in ImageSequence.Iterator(gif)]
    distinct = frames[:3] + frames[4:]
    assert len(decoded) == len(distinct)
    for (image, _), expected in zip(decoded, distinct):
        np.testing.assert_array_equal(image, expected)
    assert [ms for _, ms in decoded] == [100, 100, 200, 100, 100, 100]  # 7 frames at 10 fps: 0.7 s


def test_from_saved_run_renders_the_frames_of_a_fresh_run(tmp_path, capsys):
    args = ["paper_case2_3d", "--duration", "0.3", "--seed", "3"]
    assert cli.main(["run", *args, "--out", str(tmp_path / "run"), "--quiet"]) == 0
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["seed"] == 3
    size = ["--width", str(W), "--height", str(H), "--fps", "20"]
    assert cli.main(["render", "--from", str(tmp_path / "run"), "--out", str(tmp_path / "saved.mp4"), *size]) == 0
    assert cli.main(["render", *args, "--out", str(tmp_path / "fresh.mp4"), *size]) == 0
    assert "wrote" in capsys.readouterr().out
    saved, fresh = _frames(tmp_path / "saved.mp4"), _frames(tmp_path / "fresh.mp4")
    assert saved.shape == (6, H, W, 3)
    np.testing.assert_array_equal(saved, fresh)
    assert cli.main(["render", *args, "--seed", "4", "--out", str(tmp_path / "other.mp4"), *size]) == 0
    assert not np.array_equal(_frames(tmp_path / "other.mp4"), fresh)  # the noise, hence the motion, differs


def test_still_png_and_trail_history_of_the_frame_api(tmp_path, case1):
    sc, (row, _) = case1
    assert cli.main(["render", "paper_case1_2d", "--duration", "0.2", "--still", "0.1", "--width", str(W),
                     "--height", str(H), "--out", str(tmp_path / "s.png"), "--quiet"]) == 0
    assert iio.imread(tmp_path / "s.png").shape == (H, W, 3)
    with render.Renderer(sc, W, H, trail_seconds=1.0) as r:
        first = r.frame(row["q"][0], row["target"][0], row["obstacles"][0], 0.0)
        for k in range(0, 400, 40):  # trail=None: the renderer remembers the states it was given
            with_trail = r.frame(row["q"][k], row["target"][k], row["obstacles"][k], row["t"][k])
        no_trail = r.frame(row["q"][k], row["target"][k], row["obstacles"][k], row["t"][k],
                           trail=np.empty((0, sc.n, sc.dim)))
        assert not np.array_equal(with_trail, no_trail)
        again = r.frame(row["q"][0], row["target"][0], row["obstacles"][0], 0.0)  # time went back: new episode
    np.testing.assert_array_equal(again, first)


@pytest.mark.parametrize("argv, words", [
    (["paper_case1_2d", "--camera", "nope"], "camera"),
    (["paper_case1_2d", "--out", "x.avi"], "x.avi"),
    (["paper_case1_2d", "--width", "0"], "--width"),
    (["paper_case1_2d", "--width", "161"], "even"),
    (["paper_case1_2d", "--fps", "0"], "--fps"),
    (["paper_case1_2d", "--still", "1", "--out", "x.mp4"], ".png"),
    (["--from", "no/such/dir"], "metrics.json"),
    (["paper_case1_2d", "--controller", "irpd_smc,"], "--controller"),
])
def test_bad_render_input_is_one_line_and_status_2(tmp_path, capsys, argv, words):
    if "--out" not in argv:
        argv = [*argv, "--out", str(tmp_path / "v.mp4")]
    assert cli.main(["render", *argv, "--duration", "0.05", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err


def test_no_opengl_names_what_to_install(monkeypatch, capsys, tmp_path):
    def broken(backend):
        raise OSError(f"lib{backend} not found")

    monkeypatch.setattr(render.opengl, "_WORKING_BACKEND", None)
    monkeypatch.setattr(render.opengl, "_context_class", broken)
    with pytest.raises(render.RenderError, match="libegl1.*libosmesa6"):
        render.Renderer(load_scenario("paper_case1_2d"), W, H)
    assert cli.main(["render", "paper_case1_2d", "--out", str(tmp_path / "v.mp4"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "egl: libegl not found" in err and "osmesa" in err


def test_bad_arrays_and_camera_in_the_api(case1):
    sc, (row, _) = case1
    with pytest.raises(ScenarioError, match="camera"):
        render.Renderer(sc, W, H, camera="nope")
    with pytest.raises(ScenarioError, match="q has shape"):
        render.render_still([("x", sc, {**row, "q": row["q"][:, :2]})], "x.png", 0.0)


def test_without_ffmpeg_an_mp4_request_writes_a_gif(monkeypatch, tmp_path, case1):
    sc, (row, _) = case1
    monkeypatch.setattr(render.video, "ffmpeg_available", lambda: (False, "no ffmpeg"))
    path = render.render_video([("irpd_smc", sc, row)], tmp_path / "v.mp4", fps=10, width=W, height=H)
    assert path == tmp_path / "v.gif" and not (tmp_path / "v.mp4").exists()
    assert _frames(path).shape == (5, H, W, 3)


def test_importing_the_renderer_sets_nothing_and_the_first_frame_names_its_backend(tmp_path):
    """No environment change at import (MUJOCO_GL, read by MuJoCo's GL code, stays the user's); once a frame's
    context works, an unset MUJOCO_GL names the backend that worked."""
    import subprocess
    import sys

    code = ("import os; import nsb_mujoco.envs, nsb_mujoco.render as r; print(os.environ.get('MUJOCO_GL'));"
            "from nsb_mujoco.scenario import load_scenario; import numpy as np;"
            "sc = load_scenario('paper_case1_2d');"
            "f = r.Renderer(sc, 64, 48).frame(np.zeros((sc.n, sc.dim)), np.zeros(sc.dim), np.zeros((0, sc.dim)), 0.0);"
            "print(os.environ.get('MUJOCO_GL'), r.opengl._WORKING_BACKEND)")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    first, second = out.stdout.strip().splitlines()[-2:]
    assert first == "None"
    backend = second.split()[1]
    assert second == f"{backend} {backend}" and backend in ("egl", "osmesa")
