"""Tests of sklmotion.io: exact round trips, vertex order, natural sort, PC2 layout, bad files."""

from __future__ import annotations

import json
import os
import struct

import numpy as np
import pytest
import trimesh

import sklmotion.io as smio
from sklmotion.io import SequenceFormatError, load_sequence, natural_sort_key, save_sequence
from sklmotion.sequence import MeshSequence


def make_sequence(n_frames: int = 4, subdivisions: int = 1, seed: int = 0, fps: float = 50.0,
                  name: str = "wave") -> MeshSequence:
    """An icosphere whose vertices move randomly, with awkward (non-round) coordinates."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    rng = np.random.default_rng(seed)
    base = np.asarray(sphere.vertices)
    vertices = base[None] + 0.1 * rng.normal(size=(n_frames, *base.shape))
    vertices += rng.normal(size=(n_frames, 1, 3)) * np.pi  # frames also move in space
    return MeshSequence(vertices, np.asarray(sphere.faces), fps=fps, name=name)


def permuted(seq: MeshSequence, seed: int = 1) -> MeshSequence:
    """The same motion with the vertex order shuffled (faces renumbered to match)."""
    perm = np.random.default_rng(seed).permutation(seq.n_vertices)
    inverse = np.argsort(perm)
    return MeshSequence(seq.vertices[:, perm], inverse[seq.faces], fps=seq.fps, name=seq.name)


# ----------------------------------------------------------------------------- round trips


def test_npz_round_trip_is_exact(tmp_path):
    seq = make_sequence()
    out = save_sequence(seq, tmp_path / "walk.npz")
    back = load_sequence(out)
    assert np.array_equal(back.vertices, seq.vertices)
    assert np.array_equal(back.faces, seq.faces)
    assert back.fps == seq.fps and back.name == seq.name


def test_pc2_round_trip_exact_to_float32(tmp_path):
    seq = make_sequence()
    save_sequence(seq, tmp_path / "walk.pc2")
    back = load_sequence(tmp_path / "walk.pc2")
    assert np.array_equal(back.vertices, seq.vertices.astype(np.float32).astype(np.float64))
    assert not np.array_equal(back.vertices, seq.vertices)  # float32 really was used
    assert np.array_equal(back.faces, seq.faces)
    assert back.fps == seq.fps and back.name == seq.name


def test_pc2_layout_header_and_size(tmp_path):
    seq = make_sequence(n_frames=3)
    save_sequence(seq, tmp_path / "walk.pc2")
    raw = (tmp_path / "walk.pc2").read_bytes()
    F, V = seq.n_frames, seq.n_vertices
    assert len(raw) == 32 + 12 * F * V
    magic, version, n_v, start, sampling, n_f = struct.unpack("<12siiffi", raw[:32])
    assert (magic, version, n_v, start, sampling, n_f) == (b"POINTCACHE2\0", 1, V, 0.0, 1.0, F)
    body = np.frombuffer(raw[32:], dtype="<f4").reshape(F, V, 3)
    assert np.array_equal(body, seq.vertices.astype(np.float32))
    # The OBJ beside it is the first frame's mesh, readable by trimesh in the same order.
    mesh = trimesh.load(tmp_path / "walk.obj", process=False, maintain_order=True, force="mesh")
    assert np.allclose(mesh.vertices, seq.vertices[0], rtol=0, atol=1e-12)
    assert np.array_equal(mesh.faces, seq.faces)


def test_pc2_written_by_another_tool_from_the_spec_loads(tmp_path):
    """A cache as Blender bakes one: the header and float32 body packed here from the
    format's description, a start frame of 10, and an OBJ of another exporter beside it."""
    seq = make_sequence(n_frames=3)
    body = seq.vertices.astype("<f4")
    header = b"POINTCACHE2\0" + struct.pack("<i", 1) + struct.pack("<i", seq.n_vertices)
    header += struct.pack("<f", 10.0) + struct.pack("<f", 1.0) + struct.pack("<i", 3)
    (tmp_path / "baked.pc2").write_bytes(header + body.tobytes())
    trimesh.Trimesh(seq.vertices[0], seq.faces, process=False).export(tmp_path / "baked.obj")
    back = load_sequence(tmp_path / "baked.pc2")
    assert np.array_equal(back.vertices, body.astype(np.float64))
    assert np.array_equal(back.faces, seq.faces)
    assert back.metadata["pc2_start"] == 10.0 and back.metadata["fps_from"] == "default"


@pytest.mark.parametrize("fmt", ["obj", "ply", "off"])
def test_folder_round_trip_at_printed_precision(tmp_path, fmt):
    # OBJ/OFF print %.17g and PLY stores binary float64: all three are exact in float64.
    seq = make_sequence()
    folder = save_sequence(seq, tmp_path / "seq", format=fmt)
    names = sorted(os.listdir(folder))
    assert names == [f"frame_{i:05d}.{fmt}" for i in range(seq.n_frames)] + ["sequence.json"]
    back = load_sequence(folder)
    assert np.array_equal(back.vertices, seq.vertices)
    assert np.array_equal(back.faces, seq.faces)
    assert back.fps == seq.fps and back.name == seq.name


@pytest.mark.parametrize("fmt", ["obj", "ply", "off"])
def test_vertex_order_preserved(tmp_path, fmt):
    seq = permuted(make_sequence(n_frames=2))
    back = load_sequence(save_sequence(seq, tmp_path / "seq", format=fmt))
    assert np.array_equal(back.vertices, seq.vertices)
    assert np.array_equal(back.faces, seq.faces)


def test_obj_with_texture_and_normals_keeps_vertices(tmp_path):
    # A cube whose texture seams would make a naive loader split its 8 vertices (trimesh #1930).
    cube = trimesh.creation.box()
    v, f = np.asarray(cube.vertices), np.asarray(cube.faces)
    lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in v]
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "vn 0 0 1"]
    lines += [f"f {a + 1}/{1 + k % 4}/1 {b + 1}/{1 + (k + 1) % 4}/1 {c + 1}/{1 + (k + 2) % 4}/1"
              for k, (a, b, c) in enumerate(f)]
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "cube.obj").write_text("\n".join(lines) + "\n")
    back = load_sequence(tmp_path / "frames")
    assert back.n_vertices == 8
    assert np.array_equal(back.vertices[0], v)
    assert np.array_equal(back.faces, f)


def test_obj_polygons_and_negative_indices(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf -4 -3 -2 -1\n")
    seq = load_sequence(path)
    assert seq.n_frames == 1
    assert seq.faces.tolist() == [[0, 1, 2], [0, 2, 3]]


_QUAD = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


@pytest.mark.parametrize("text, vectorised", [
    (_QUAD + "f 1 2 3\nf 1 3 4\n", True),
    (_QUAD + "f 1 2 3 4\n", True),  # a quad: a fan of two triangles
    ("vt 0 0\n" + _QUAD + "vn 0 0 1\nf 1/1/1 2/1/1 3/1/1\nf 1//1 3//1 4//1\n", True),
    ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf -3 -2 -1\nv 0 1 0\nf -4 -2 -1\n", True),
    ("# comment\r\nv 0 0 0 1\r\nv  1 0 0 1\r\nv 1 1 0 1\r\no part\r\nf 1  2 3 \r\n", True),
    ("# comment\r\n\tv 0 0 0 1\r\nv  1 0 0\r\nv 1 1 0\r\no part\r\nf\t1 2 3\r\n", False),
    ("v 0 0 0\nv 1 0 0 # a comment\nv 1 1 0\nf 1 2 3\n", False),
    ("v 0 0 0\nv\xa01 0 0\nv 1 1 0\n\nf 1 2 3\n", False),  # a no-break space after v

    (_QUAD, True),  # a point cloud
    (_QUAD + "f 1 2 3\nf 1 2 3 4\n", False),  # triangles and a quad mixed
])
def test_obj_reader_fast_path_equals_the_line_by_line_reader(tmp_path, text, vectorised):
    from sklmotion._io_mesh import _parse_obj_checked, _parse_obj_fast

    path = tmp_path / "frame.obj"
    path.write_bytes(text.encode())
    vertices, faces = smio.read_mesh(path)
    expected = _parse_obj_checked(path, text)
    assert np.array_equal(vertices, expected[0]) and np.array_equal(faces, expected[1])
    assert faces.dtype == np.int64 and faces.shape[1] == 3
    assert (_parse_obj_fast(text) is not None) == vectorised


@pytest.mark.parametrize("face, message", [
    ("f 1 2 0", "0 is not a valid OBJ index"),
    ("f 1 2 -9", "out of range"),
    ("f 1 2 x", "malformed face"),
    ("f 1 2", "at least 3 vertices"),
])
def test_obj_face_errors_name_the_line(tmp_path, face, message):
    path = tmp_path / "frame.obj"
    path.write_text(_QUAD + "f 1 2 3\n" + face + "\n")
    with pytest.raises(SequenceFormatError, match=f"line 6: .*{message}"):
        smio.read_mesh(path)


def test_natural_sort_of_frame_names(tmp_path):
    seq = make_sequence(n_frames=12)
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, frame in enumerate(seq.vertices):  # frame2.obj ... frame10.obj: not zero padded
        (folder / f"Frame{i}.obj").write_bytes(smio._obj_bytes(frame, seq.faces))
    back = load_sequence(folder, fps=30)
    assert np.array_equal(back.vertices, seq.vertices)
    assert back.fps == 30 and back.name == "frames"
    assert back.metadata["files"][:3] == ["Frame0.obj", "Frame1.obj", "Frame2.obj"]
    assert sorted(["a10b2", "a2b10", "a2b9"], key=natural_sort_key) == ["a2b9", "a2b10", "a10b2"]


def _export_frames(folder, seq, names):
    folder.mkdir()
    for name, frame in zip(names, seq.vertices, strict=True):
        (folder / name).write_bytes(smio._obj_bytes(frame, seq.faces))


@pytest.mark.parametrize("numbers, message", [
    ([1, 2, 3, 5, 6], r"numbered 1 to 6 with frame number 4 missing between walk_0003\.obj "
                      r"and walk_0005\.obj"),
    ([0, 1, 5, 6, 7], r"frame numbers 2, 3, 4 missing between walk_0001\.obj"),
    ([0, 2, 4, 7, 9], r"the numbers step by 2 but by 3 between walk_0004\.obj and "
                      r"walk_0007\.obj"),
])
def test_a_gap_in_the_frame_numbers_is_named(tmp_path, numbers, message):
    seq = make_sequence(n_frames=len(numbers))
    _export_frames(tmp_path / "walk", seq, [f"walk_{n:04d}.obj" for n in numbers])
    with pytest.raises(SequenceFormatError, match=message):
        load_sequence(tmp_path / "walk")


def test_a_repeated_frame_number_is_named(tmp_path):
    seq = make_sequence(n_frames=4)
    _export_frames(tmp_path / "walk", seq, ["f1.obj", "f2.obj", "f02.obj", "f3.obj"])
    with pytest.raises(SequenceFormatError, match=r"f2\.obj and f02\.obj have the same frame "
                                                  r"number 2|f02\.obj and f2\.obj have"):
        load_sequence(tmp_path / "walk")


def test_constant_steps_and_unnumbered_names_load(tmp_path):
    seq = make_sequence(n_frames=4)
    _export_frames(tmp_path / "every_other", seq, [f"t{n}.obj" for n in (10, 12, 14, 16)])
    assert np.array_equal(load_sequence(tmp_path / "every_other").vertices, seq.vertices)
    _export_frames(tmp_path / "named", seq, ["a.obj", "b.obj", "c7.obj", "d.obj"])
    assert load_sequence(tmp_path / "named").n_frames == 4


def test_fps_argument_wins_over_sidecar_and_default_is_25(tmp_path):
    seq = make_sequence(n_frames=2, fps=50)
    folder = save_sequence(seq, tmp_path / "seq")
    assert load_sequence(folder).fps == 50
    assert load_sequence(folder, fps=12.5, name="other").fps == 12.5
    (folder / "sequence.json").unlink()
    back = load_sequence(folder)
    assert back.fps == 25.0 and back.name == "seq"


def test_metadata_says_where_the_frame_rate_came_from(tmp_path):
    seq = make_sequence(n_frames=2, fps=50)
    folder = save_sequence(seq, tmp_path / "seq")
    paths = [folder, save_sequence(seq, tmp_path / "s.npz"),
             save_sequence(seq, tmp_path / "s.pc2")]
    for path in paths:
        assert load_sequence(path).metadata["fps_from"] == "file"
        assert load_sequence(path, fps=50).metadata["fps_from"] == "argument"
    (folder / "sequence.json").unlink()
    np.savez(tmp_path / "bare.npz", vertices=seq.vertices, faces=seq.faces)
    for path in (folder, tmp_path / "bare.npz", folder / "frame_00000.obj"):
        assert load_sequence(path).metadata["fps_from"] == "default"


# ----------------------------------------------------------------------------- bad input


@pytest.fixture
def obj_folder(tmp_path):
    seq = make_sequence(n_frames=4)
    return save_sequence(seq, tmp_path / "seq"), seq


def _rewrite(path, vertices, faces):
    path.write_bytes(smio._obj_bytes(vertices, faces))


def test_vertex_count_mismatch_names_file_and_frame(obj_folder):
    folder, seq = obj_folder
    _rewrite(folder / "frame_00002.obj", seq.vertices[2, :-1], seq.faces[:-5] % 41)
    with pytest.raises(SequenceFormatError, match=r"frame_00002\.obj \(frame 2\).*41 vertices"):
        load_sequence(folder)


def test_face_mismatch_names_file_and_frame(obj_folder):
    folder, seq = obj_folder
    faces = seq.faces.copy()
    faces[0] = faces[0, ::-1]
    _rewrite(folder / "frame_00003.obj", seq.vertices[3], faces)
    with pytest.raises(SequenceFormatError, match=r"frame_00003\.obj \(frame 3\): faces differ"):
        load_sequence(folder)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_vertex_names_file_and_frame(obj_folder, bad):
    folder, seq = obj_folder
    vertices = seq.vertices[1].copy()
    vertices[7, 1] = bad
    _rewrite(folder / "frame_00001.obj", vertices, seq.faces)
    with pytest.raises(SequenceFormatError, match=r"frame_00001\.obj \(frame 1\): vertex 7"):
        load_sequence(folder)


def test_face_index_out_of_range_names_file(obj_folder):
    folder, seq = obj_folder
    faces = seq.faces.copy()
    faces[5, 2] = seq.n_vertices + 3
    _rewrite(folder / "frame_00000.obj", seq.vertices[0], faces)
    with pytest.raises(SequenceFormatError, match=r"frame_00000\.obj: face 5 .* out of range"):
        load_sequence(folder)


def test_face_index_out_of_range_in_off_names_file(tmp_path):
    (tmp_path / "f").mkdir()
    (tmp_path / "f" / "a.off").write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n")
    with pytest.raises(SequenceFormatError, match=r"a\.off"):
        load_sequence(tmp_path / "f")


def test_empty_folder_and_folder_without_meshes(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(SequenceFormatError, match=r"empty: no mesh files"):
        load_sequence(tmp_path / "empty")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "readme.txt").write_text("hello")
    with pytest.raises(SequenceFormatError, match=r"no mesh files \(.*\) in the folder$"):
        load_sequence(tmp_path / "notes")
    (tmp_path / "dan").mkdir()  # a subject's folder instead of one of its motions
    for motion in ("walk", "duck"):
        save_sequence(make_sequence(n_frames=2), tmp_path / "dan" / motion)
    with pytest.raises(SequenceFormatError, match=r"dan: no mesh files .* in the folder; it "
                                                  r"holds folders duck, walk: give the folder"):
        load_sequence(tmp_path / "dan")


def test_missing_path_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        load_sequence(tmp_path / "nowhere")


def test_unreadable_files_name_the_file(obj_folder, tmp_path):
    folder, seq = obj_folder
    (folder / "frame_00001.obj").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(SequenceFormatError, match=r"frame_00001\.obj: cannot read"):
        load_sequence(folder)
    (folder / "frame_00001.obj").write_text("v 1 2 3\nv 1 2 x\nf 1 1 1\n")
    with pytest.raises(SequenceFormatError,
                       match=r"frame_00001\.obj, line 2: vertex coordinate 'x' is not a"):
        load_sequence(folder)
    (folder / "frame_00001.obj").write_text("v 0,5 1,25 2\n")  # a decimal comma
    with pytest.raises(SequenceFormatError, match=r"line 1: vertex coordinate '0,5'"):
        load_sequence(folder)
    (folder / "frame_00001.obj").write_text("just some text\n")
    with pytest.raises(SequenceFormatError, match=r"frame_00001\.obj: no vertices"):
        load_sequence(folder)
    (tmp_path / "plys").mkdir()
    (tmp_path / "plys" / "a.ply").write_bytes(b"ply\nformat nonsense\n")
    with pytest.raises(SequenceFormatError, match=r"a\.ply"):
        load_sequence(tmp_path / "plys")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(SequenceFormatError, match=r"bad\.npz: not an \.npz archive"):
        load_sequence(tmp_path / "bad.npz")


def test_mixed_formats_in_folder(obj_folder):
    folder, seq = obj_folder
    (folder / "frame_00009.ply").write_bytes(smio._ply_bytes(seq.vertices[0], seq.faces))
    with pytest.raises(SequenceFormatError, match="mixes mesh formats"):
        load_sequence(folder)


def test_npz_missing_array_and_nan_frame(tmp_path):
    np.savez(tmp_path / "a.npz", vertices=np.zeros((2, 3, 3)))
    with pytest.raises(SequenceFormatError, match=r"a\.npz: the archive has no faces"):
        load_sequence(tmp_path / "a.npz")
    v = np.zeros((3, 3, 3))
    v[2, 1, 0] = np.nan
    np.savez(tmp_path / "b.npz", vertices=v, faces=np.array([[0, 1, 2]]))
    with pytest.raises(SequenceFormatError, match=r"b\.npz \(frame 2\): vertex 1"):
        load_sequence(tmp_path / "b.npz")


@pytest.fixture
def pc2_file(tmp_path):
    seq = make_sequence(n_frames=3)
    return save_sequence(seq, tmp_path / "walk.pc2"), seq


def test_pc2_bad_magic(pc2_file):
    path, _ = pc2_file
    raw = bytearray(path.read_bytes())
    raw[:11] = b"POINTCACHE3"
    path.write_bytes(bytes(raw))
    with pytest.raises(SequenceFormatError, match=r"walk\.pc2: invalid header: magic"):
        load_sequence(path)


def test_pc2_truncated_and_size_mismatch(pc2_file):
    path, seq = pc2_file
    raw = path.read_bytes()
    path.write_bytes(raw[:20])
    with pytest.raises(SequenceFormatError, match=r"walk\.pc2: missing header"):
        load_sequence(path)
    path.write_bytes(raw[:-12])
    with pytest.raises(SequenceFormatError, match=r"size mismatch: the header says 3 frames"):
        load_sequence(path)


def test_pc2_non_positive_frame_count(pc2_file):
    path, seq = pc2_file
    raw = bytearray(path.read_bytes())
    raw[28:32] = struct.pack("<i", 0)
    path.write_bytes(bytes(raw))
    with pytest.raises(SequenceFormatError, match="0 frames"):
        load_sequence(path)


def test_pc2_nan_frame_named(pc2_file):
    path, seq = pc2_file
    raw = bytearray(path.read_bytes())
    offset = 32 + 12 * (2 * seq.n_vertices + 4)  # frame 2, vertex 4
    raw[offset:offset + 4] = struct.pack("<f", np.nan)
    path.write_bytes(bytes(raw))
    with pytest.raises(SequenceFormatError, match=r"walk\.pc2 \(frame 2\): vertex 4"):
        load_sequence(path)


def test_pc2_missing_or_mismatched_obj(pc2_file):
    path, seq = pc2_file
    obj = path.with_suffix(".obj")
    _rewrite(obj, seq.vertices[0, :-2], seq.faces[:3] % 40)
    with pytest.raises(SequenceFormatError, match=r"vertex count mismatch.*walk\.obj has 40"):
        load_sequence(path)
    obj.unlink()
    with pytest.raises(SequenceFormatError, match=r"walk\.obj\) is missing"):
        load_sequence(path)


# ----------------------------------------------------------------------------- saving


@pytest.mark.parametrize("target", ["walk.npz", "walk.pc2", "seq"])
def test_refuses_to_overwrite_unless_asked(tmp_path, target):
    seq, other = make_sequence(seed=0), make_sequence(seed=5)
    path = save_sequence(seq, tmp_path / target)
    before = {p.name: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    with pytest.raises(FileExistsError, match=target):
        save_sequence(other, tmp_path / target)
    after = {p.name: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    assert after == before
    save_sequence(other, path, overwrite=True)
    assert np.array_equal(load_sequence(path).vertices,
                          load_sequence(save_sequence(other, tmp_path / ("x" + target))).vertices)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_pc2_refuses_when_only_the_obj_exists(tmp_path):
    (tmp_path / "walk.obj").write_text("user's own mesh\n")
    with pytest.raises(FileExistsError, match=r"walk\.obj"):
        save_sequence(make_sequence(), tmp_path / "walk.pc2")
    assert not (tmp_path / "walk.pc2").exists()
    assert (tmp_path / "walk.obj").read_text() == "user's own mesh\n"


def test_overwrite_folder_shrinks_sequence_and_keeps_foreign_files_safe(tmp_path):
    folder = save_sequence(make_sequence(n_frames=5), tmp_path / "seq")
    save_sequence(make_sequence(n_frames=2), folder, overwrite=True)
    assert load_sequence(folder).n_frames == 2  # no stale frames from the longer sequence
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="notes.txt"):
        save_sequence(make_sequence(n_frames=3), folder, overwrite=True)
    assert (folder / "notes.txt").read_text() == "mine"
    assert load_sequence(folder, fps=None).n_frames == 2


def test_existing_empty_folder_is_filled(tmp_path):
    (tmp_path / "seq").mkdir()
    save_sequence(make_sequence(n_frames=2), tmp_path / "seq", format="ply")
    assert load_sequence(tmp_path / "seq").n_frames == 2


def _failing_after(monkeypatch, n_ok):
    """Make the OBJ frame writer fail on its (n_ok + 1)-th call."""
    calls = {"n": 0}
    real = smio._WRITERS["obj"]

    def writer(vertices, faces):
        calls["n"] += 1
        if calls["n"] > n_ok:
            raise OSError("disk full (simulated)")
        return real(vertices, faces)

    monkeypatch.setitem(smio._WRITERS, "obj", writer)


def test_folder_write_failure_leaves_nothing(tmp_path, monkeypatch):
    _failing_after(monkeypatch, n_ok=2)
    with pytest.raises(OSError, match="simulated"):
        save_sequence(make_sequence(n_frames=4), tmp_path / "seq")
    assert list(tmp_path.iterdir()) == []


def test_folder_overwrite_failure_keeps_old_sequence(tmp_path, monkeypatch):
    old = make_sequence(n_frames=3, seed=0)
    folder = save_sequence(old, tmp_path / "seq")
    _failing_after(monkeypatch, n_ok=1)
    with pytest.raises(OSError, match="simulated"):
        save_sequence(make_sequence(n_frames=4, seed=9), folder, overwrite=True)
    assert [p.name for p in tmp_path.iterdir()] == ["seq"]
    assert np.array_equal(load_sequence(folder).vertices, old.vertices)


@pytest.mark.parametrize("target", ["walk.npz", "walk.pc2"])
def test_file_write_failure_leaves_no_partial_file(tmp_path, monkeypatch, target):
    old = make_sequence(seed=0)
    save_sequence(old, tmp_path / target)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    real_replace = os.replace

    def replace(src, dst):  # the rename onto the target fails
        if str(dst).endswith(target):
            raise OSError("rename failed (simulated)")
        return real_replace(src, dst)

    monkeypatch.setattr(smio.os, "replace", replace)
    with pytest.raises(OSError, match="simulated"):
        save_sequence(make_sequence(seed=3), tmp_path / target, overwrite=True)
    monkeypatch.undo()
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert set(after) == set(before)  # no temporary file left
    assert after[target] == before[target]  # the target itself is intact


@pytest.mark.parametrize(("target", "n_ok"), [("walk.npz", 0), ("walk.pc2", 0), ("walk.pc2", 1)])
def test_write_failure_midway_removes_temporary_files(tmp_path, monkeypatch, target, n_ok):
    # .pc2 writes two files (cache and OBJ): a failure on either leaves neither behind.
    calls = {"n": 0}
    real_fsync = os.fsync

    def fsync(fd):
        calls["n"] += 1
        if calls["n"] > n_ok:
            raise OSError("I/O error (simulated)")
        return real_fsync(fd)

    monkeypatch.setattr(smio.os, "fsync", fsync)
    with pytest.raises(OSError, match="simulated"):
        save_sequence(make_sequence(), tmp_path / target)
    assert list(tmp_path.iterdir()) == []


def test_format_argument_appends_missing_suffix(tmp_path):
    seq = make_sequence(n_frames=2)
    out = save_sequence(seq, tmp_path / "walk", format="pc2")
    assert out == tmp_path / "walk.pc2" and (tmp_path / "walk.obj").is_file()
    assert np.array_equal(load_sequence(out).faces, seq.faces)
    assert save_sequence(seq, tmp_path / "walk", format="npz") == tmp_path / "walk.npz"


def test_save_argument_errors(tmp_path):
    seq = make_sequence(n_frames=1)
    with pytest.raises(ValueError, match="format must be one of"):
        save_sequence(seq, tmp_path / "x", format="stl")
    with pytest.raises(ValueError, match="not one .obj file"):
        save_sequence(seq, tmp_path / "x.obj")
    with pytest.raises(ValueError, match="does not match"):
        save_sequence(seq, tmp_path / "x.pc2", format="npz")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        save_sequence(seq, tmp_path / "no" / "x.npz")
    bad = make_sequence(n_frames=3)
    bad.vertices[2, 4, 0] = np.nan
    with pytest.raises(ValueError, match="frame 2: vertex 4 is not finite"):
        save_sequence(bad, tmp_path / "bad.npz")
    assert not (tmp_path / "bad.npz").exists()
    with pytest.raises(TypeError, match="MeshSequence"):
        save_sequence(seq.vertices, tmp_path / "x.npz")


def test_sidecar_contents(tmp_path):
    folder = save_sequence(make_sequence(n_frames=2, fps=50, name="jump"), tmp_path / "s")
    meta = json.loads((folder / "sequence.json").read_text())
    assert meta == {"fps": 50.0, "name": "jump", "n_frames": 2, "format": "obj"}
    (folder / "sequence.json").write_text('{"fps": -1}')
    with pytest.raises(SequenceFormatError, match="fps must be a positive number"):
        load_sequence(folder)


def test_outputs_are_not_left_private(tmp_path):
    # tempfile makes 0600 files / 0700 folders; what is renamed into place must get the
    # permissions a plain open() would give under the umask.
    import os
    import stat

    from sklmotion.io import atomic_write

    mask = os.umask(0o022)
    try:
        seq = MeshSequence(np.zeros((2, 3, 3)), np.array([[0, 1, 2]]))
        f = save_sequence(seq, tmp_path / "a.npz")
        d = save_sequence(seq, tmp_path / "frames", format="obj")
        t = atomic_write(tmp_path / "t.bin", lambda fh: fh.write(b"x"))
    finally:
        os.umask(mask)
    assert stat.S_IMODE(f.stat().st_mode) == 0o644
    assert stat.S_IMODE(t.stat().st_mode) == 0o644
    assert stat.S_IMODE(d.stat().st_mode) == 0o755
