"""The headless mesh renderer: figures, culling, PNG writing and its refusals."""

import os

import numpy as np
import pytest
import trimesh

pytest.importorskip("matplotlib")

from sklmotion.plotting import render_frames, save_figure, select_frames  # noqa: E402
from sklmotion.plotting.meshes import _camera, _orientation_sign, _shaded_triangles  # noqa: E402
from sklmotion.sequence import MeshSequence  # noqa: E402


@pytest.fixture
def boxes():
    box = trimesh.creation.box(extents=(0.4, 0.3, 1.7))
    v = box.vertices + [0, 0, 0.85]
    frames = np.stack([v + [0, 0.2 * i, 0] for i in range(6)])
    seq = MeshSequence(frames, box.faces, fps=25, name="box",
                       metadata={"phase": np.linspace(0, 1, 6) ** 2})
    return seq, MeshSequence(frames * 1.1, box.faces, fps=50, name="big box")


def _is_png(path):
    with open(path, "rb") as fh:
        return fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_grid_has_one_panel_per_sequence_and_frame(boxes):
    fig = render_frames(list(boxes), frames=[0, 2, 5])
    assert len(fig.axes) == 6
    # The shaded triangles are drawn: each panel holds a polygon collection.
    assert all(len(ax.collections) >= 2 for ax in fig.axes)


def test_path_layout_overlays_frames(boxes):
    fig = render_frames(list(boxes), frames=3, layout="path")
    assert len(fig.axes) == 2


def test_writes_png_and_refuses_to_overwrite(boxes, tmp_path):
    out = tmp_path / "preview.png"
    render_frames(boxes[0], frames=2, path=out)
    assert out.stat().st_size > 1000 and _is_png(out)
    before = out.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        render_frames(boxes[0], frames=3, path=out)
    assert out.read_bytes() == before
    render_frames(boxes[0], frames=3, path=out, overwrite=True)
    assert out.read_bytes() != before
    assert sorted(os.listdir(tmp_path)) == ["preview.png"]  # no temporary file left


def test_save_figure_errors(boxes, tmp_path):
    fig = render_frames(boxes[0], frames=1)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        save_figure(fig, tmp_path / "missing" / "a.png")
    with pytest.raises(IsADirectoryError):
        save_figure(fig, tmp_path)


def test_image_shows_the_body(tmp_path):
    from matplotlib.image import imread

    from sklmotion.datasets.body import make_subject
    from sklmotion.datasets.motions import make_motion

    subject = make_subject(900, random_state=0)
    seq = make_motion(subject, "walk", n_frames=4, random_state=0)
    out = tmp_path / "walk.png"
    render_frames(seq, frames=[0, 3], path=out)
    img = imread(out)[..., :3]
    blue = (img[..., 2] > img[..., 0] + 0.15)  # the default first body colour
    assert 0.02 < blue.mean() < 0.5


def test_back_faces_are_culled_and_sorted():
    box = trimesh.creation.box()
    front = _camera(0.0, 0.0)  # looking at the +y face
    light = front[2]
    screen, colors, depth = _shaded_triangles(box.vertices, box.faces, (1, 0, 0), front, light)
    assert len(screen) == 2  # only the two triangles of the face towards the camera
    screen, _, depth = _shaded_triangles(box.vertices, box.faces, (1, 0, 0),
                                         _camera(30.0, 30.0), light)
    assert len(screen) == 6 and np.all(np.diff(depth) >= 0)  # three faces, far to near
    assert _orientation_sign(box.vertices, box.faces) == 1.0
    assert _orientation_sign(box.vertices, box.faces[:, ::-1]) == -1.0


def test_frame_selection(boxes):
    seq = boxes[0]
    assert select_frames(seq, 3).tolist() == [0, 2, 5]
    assert select_frames(seq, [-1]).tolist() == [5]
    assert select_frames(seq, phases=[0.0, 0.04, 1.0]).tolist() == [0, 1, 5]
    with pytest.raises(IndexError, match="out of range"):
        select_frames(seq, [6])
    with pytest.raises(ValueError, match="no metadata"):
        select_frames(boxes[1], phases=[0.5])
    with pytest.raises(ValueError, match="either frames or phases"):
        select_frames(seq, 2, phases=[0.5])


def test_bad_arguments(boxes):
    with pytest.raises(ValueError, match="layout"):
        render_frames(boxes[0], layout="spiral")
    with pytest.raises(TypeError, match="MeshSequence"):
        render_frames([np.zeros((3, 3))])
    with pytest.raises(ValueError, match="2 lists given for 1 sequences|1 lists"):
        render_frames([boxes[0]], frames=[[0], [1]])


def _pixels(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba()).copy()


def test_a_y_up_capture_is_drawn_upright():
    # The same walk stored y-up (facing +z, as most OBJ exports): drawn like the z-up one,
    # whether its up axis is found or given; drawn as if z-up, the body lies on the floor.
    from sklmotion.datasets.body import make_subject
    from sklmotion.datasets.motions import make_motion

    subject = make_subject(900, random_state=0)
    z_up = make_motion(subject, "walk", n_frames=4, random_state=0)
    z_up = MeshSequence(z_up.vertices, z_up.faces, fps=z_up.fps)  # no floor metadata
    to_y_up = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]).T
    y_up = MeshSequence(z_up.vertices @ to_y_up.T, z_up.faces, fps=z_up.fps)
    reference = _pixels(render_frames(z_up, frames=[0, 3]))
    assert np.array_equal(_pixels(render_frames(y_up, frames=[0, 3])), reference)
    assert np.array_equal(_pixels(render_frames(y_up, frames=[0, 3], up_axis="y")), reference)
    both = _pixels(render_frames([z_up, y_up], frames=[0, 3], up_axis=["z", [0, 1, 0]]))
    assert np.array_equal(both, _pixels(render_frames([z_up, z_up], frames=[0, 3])))
    lying = _pixels(render_frames(y_up, frames=[0, 3], up_axis="z"))
    assert lying.shape != reference.shape or not np.array_equal(lying, reference)
    with pytest.raises(ValueError, match="2 given for 1 sequences"):
        render_frames(y_up, up_axis=["y", "z"])
    with pytest.raises(ValueError, match="up_axis"):
        render_frames(y_up, up_axis="w")


def test_values_colour_the_surface_through_the_colormap(boxes):
    from matplotlib import colormaps

    seq = boxes[0]
    high = np.full((seq.n_frames, seq.n_vertices), 2.0)
    img = _pixels(render_frames(seq, frames=[0], values=[high], value_range=(0.0, 1.0)))
    rgb = img[..., :3].reshape(-1, 3) / 255.0
    top = np.asarray(colormaps["viridis"](1.0)[:3])
    # every lit pixel of the body has the hue of the colormap's top (shaded: scaled)
    body = rgb[(np.abs(rgb - rgb[:, :1]).max(axis=1) > 0.2)]  # not grey floor or white
    assert len(body) > 100
    hue = body / body.max(axis=1, keepdims=True)
    np.testing.assert_allclose(np.median(hue, axis=0), top / top.max(), atol=0.08)
    plain = _pixels(render_frames(seq, frames=[0]))
    assert not np.array_equal(plain, img)
    with pytest.raises(ValueError, match=r"values\[0\] must be finite numbers of shape"):
        render_frames(seq, values=[high[:, :3]])
    with pytest.raises(ValueError, match="1 sequences"):
        render_frames(seq, values=[None, high])
    with pytest.raises(ValueError, match="value_range"):
        render_frames(seq, values=[high], value_range=(1.0, 1.0))
