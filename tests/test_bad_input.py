"""Bad input and faults as a user meets them: one test (at least) per finding of issue 11.

Each finding was reproduced on main before the fix (bc10579): a pickled model ran its
payload, a re-indexed mesh was transferred into garbage with exit 0, a missing frame
loaded silently, a bad --preview failed after the output was written, a text or empty
model file gave a traceback, tabs/BOM in OBJ files dropped faces and ._ files counted as
frames, killed saves left temporary files forever, a kill between the .pc2 and .obj
renames loaded silently with the wrong fps, user errors exited 1, and a text .npz / NaN
input got numpy's and sklearn's generic messages.

The models are fitted on small tube meshes (a fraction of a second). Kills are real:
the save runs in a forked child that SIGKILLs itself at the chosen step.
"""

from __future__ import annotations

import fractions
import json
import os
import pickle
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _tube import bend_sequence, three_part_tube

import sklmotion.io as smio
from sklmotion.cli import main
from sklmotion.io import SequenceFormatError, load_sequence, save_sequence
from sklmotion.persistence import (
    ModelFileError,
    UntrustedModelError,
    is_trusted_type,
    load_model,
    model_untrusted_types,
    save_model,
)
from sklmotion.sequence import MeshSequence
from sklmotion.transfer import MotionTransfer

KEYPOSES = [[0, 0], [12, 12], [23, 23]]


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    """Two tube 'subjects' (98 and 142 vertices), two training motions each, written as a
    user would have them, a pairs file for `sklmotion fit` and a fitted skops model."""
    root = tmp_path_factory.mktemp("captures")
    vs, fs, seg_s = three_part_tube(12, 8)
    vt, ft, seg_t = three_part_tube(15, 9)
    source = [MeshSequence(bend_sequence(vs, 24, k), fs, fps=25, name=f"src{k}")
              for k in range(2)]
    target = [MeshSequence(bend_sequence(vt, 24, 10 + k), ft, fps=50, name=f"tgt{k}")
              for k in range(2)]
    pairs = []
    for k in range(2):
        save_sequence(source[k], root / f"src{k}.npz")
        save_sequence(target[k], root / f"tgt{k}.npz")
        pairs.append({"source": f"src{k}.npz", "target": f"tgt{k}.npz", "keyposes": KEYPOSES})
    (root / "pairs.json").write_text(json.dumps({"pairs": pairs}))
    model = MotionTransfer(n_components=3, random_state=0).fit(
        source, target, [np.array(KEYPOSES)] * 2,
        source_segmentation=seg_s, target_segmentation=seg_t)
    save_model(model, root / "model.skops")
    novel = MeshSequence(bend_sequence(vs, 10, 99), fs, fps=25, name="novel")
    save_sequence(novel, root / "novel.npz")
    return {"root": root, "model": model, "novel": novel, "source": source,
            "target": target, "seg": (seg_s, seg_t)}


def _run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert "Traceback" not in err
    errors = [line for line in lines if "error:" in line]
    assert len(errors) == 1, err
    return errors[0]


def _killed_child(action, at_replace: int | None = None, patch=(os, "replace")) -> None:
    """Run ``action()`` in a forked child that SIGKILLs itself on its ``at_replace``-th
    call to ``patch`` (default os.replace; 1-based; None: never), as a kill -9 would."""
    pid = os.fork()
    if pid == 0:  # child: no pytest machinery, no cleanup, no atexit
        try:
            if at_replace is not None:
                owner, name = patch
                real, calls = getattr(owner, name), [0]

                def killing(*args, **kwargs):
                    calls[0] += 1
                    if calls[0] == at_replace:
                        os.kill(os.getpid(), signal.SIGKILL)
                    return real(*args, **kwargs)

                setattr(owner, name, killing)
            action()
        finally:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL


# ---------------------------------------------------------------- 1 model files run code


def test_1_pickled_model_is_refused_and_its_payload_never_runs(captures, tmp_path):
    marker = tmp_path / "payload-ran"

    class Payload:
        def __reduce__(self):
            return (os.mkdir, (str(marker),))

    evil = tmp_path / "evil.joblib"
    evil.write_bytes(pickle.dumps(Payload()))
    result = subprocess.run(
        [sys.executable, "-m", "sklmotion.cli", "transfer", str(evil),
         str(captures["root"] / "novel.npz"), "--out", str(tmp_path / "out.npz")],
        capture_output=True, text=True, env={**os.environ, "PYTHONPATH": os.pathsep.join(
            [str(Path(__file__).parents[1]), os.environ.get("PYTHONPATH", "")])})
    assert result.returncode == 2
    line = _one_line_error(result.stderr)
    assert "evil.joblib" in line and "pickle" in line and "--trust-model" in line
    assert not marker.exists() and not (tmp_path / "out.npz").exists()


def test_1_skops_model_round_trips_without_trust(captures):
    path = captures["root"] / "model.skops"
    assert model_untrusted_types(path) == []  # every type in a fitted model is trusted
    back = load_model(path)
    assert isinstance(back, MotionTransfer)
    novel = captures["novel"]
    expected = captures["model"].transfer(novel).vertices
    np.testing.assert_allclose(back.transfer(novel).vertices, expected, rtol=0, atol=1e-9)
    assert back.source_fingerprint_ == captures["model"].source_fingerprint_


def test_1_foreign_types_in_a_skops_file_are_named_and_need_trust(captures, tmp_path,
                                                                   capsys):
    model = load_model(captures["root"] / "model.skops")
    model.note_ = fractions.Fraction(1, 3)  # a class of no trusted package
    path = save_model(model, tmp_path / "odd.skops")
    with pytest.raises(UntrustedModelError, match=r"fractions\.Fraction"):
        load_model(path)
    out = tmp_path / "out.npz"
    code, _, err = _run(["transfer", path, captures["root"] / "novel.npz", "--out", out],
                        capsys)
    assert code == 2 and "fractions.Fraction" in _one_line_error(err) and not out.exists()
    code, _, _ = _run(["transfer", path, captures["root"] / "novel.npz", "--out", out,
                       "--trust-model"], capsys)
    assert code == 0 and load_sequence(out).n_frames == captures["novel"].n_frames


def test_1_trusted_types_come_from_the_packages_not_a_list():
    assert is_trusted_type("sklmotion.fingerprint.MeshFingerprint")
    assert is_trusted_type("sklearn.gaussian_process.kernels.ConstantKernel")
    assert is_trusted_type("scipy.sparse._csr.csr_matrix")
    for name in ("builtins.eval", "os.system", "numpy.load", "sklmotion.io.load_sequence",
                 "sklmotion.io.os", "sklmotion.no_such.Class", "fractions.Fraction",
                 "sklmotion.cli.Path",  # a pathlib class re-exported by our module
                 # classes of trusted packages whose constructor opens a named file
                 "numpy.memmap", "scipy.io._fortran.FortranFile",
                 "scipy.io._netcdf.netcdf_file", "sklearn.utils._testing.TempMemmap"):
        assert not is_trusted_type(name), name


def test_1_every_class_of_the_package_is_trusted():
    import importlib
    import inspect
    import pkgutil

    import sklmotion

    names = []
    for info in pkgutil.walk_packages(sklmotion.__path__, "sklmotion."):
        module = importlib.import_module(info.name)
        names += [f"{cls.__module__}.{cls.__qualname__}"
                  for _, cls in inspect.getmembers(module, inspect.isclass)
                  if cls.__module__ == info.name]
    assert "sklmotion.transfer.MotionTransfer" in names and len(names) > 30
    assert [name for name in names if not is_trusted_type(name)] == []


def test_1_model_variants_round_trip_through_skops(captures, tmp_path):
    seg_s, seg_t = captures["seg"]
    model = MotionTransfer(n_components=2, child_placement=True, random_state=0).fit(
        captures["source"], captures["target"], [np.array(KEYPOSES)] * 2,
        source_segmentation=seg_s, target_segmentation=seg_t)
    back = load_model(save_model(model, tmp_path / "placement.skops"))
    novel = captures["novel"]
    np.testing.assert_allclose(back.transfer(novel, raw=True).vertices,
                               model.transfer(novel, raw=True).vertices, rtol=0, atol=1e-9)


def test_1_fit_writes_skops_and_joblib_needs_trust(captures, tmp_path, capsys):
    root = captures["root"]
    code, out, _ = _run(["fit", root / "pairs.json", "--model", tmp_path / "m.skops",
                         "--n-components", "3"], capsys)
    assert code == 0 and (tmp_path / "m.skops").read_bytes()[:2] == b"PK"
    assert isinstance(load_model(tmp_path / "m.skops"), MotionTransfer)
    code, out, _ = _run(["fit", root / "pairs.json", "--model", tmp_path / "m.joblib",
                         "--n-components", "3"], capsys)
    assert code == 0 and "--trust-model" in out
    code, _, err = _run(["transfer", tmp_path / "m.joblib", root / "novel.npz",
                         "--out", tmp_path / "o.npz"], capsys)
    assert code == 2 and "--trust-model" in _one_line_error(err)
    code, _, _ = _run(["transfer", tmp_path / "m.joblib", root / "novel.npz",
                       "--out", tmp_path / "o.npz", "--trust-model"], capsys)
    assert code == 0


# ------------------------------------------------------- 2 re-indexed mesh not caught


def test_2_reindexed_source_mesh_is_refused_naming_the_difference(captures, tmp_path,
                                                                   capsys):
    novel = captures["novel"]
    perm = np.random.default_rng(0).permutation(novel.n_vertices)
    reindexed = MeshSequence(novel.vertices[:, perm], np.argsort(perm)[novel.faces],
                             fps=novel.fps, name="reindexed")
    save_sequence(reindexed, tmp_path / "reindexed.npz")
    out = tmp_path / "out.npz"
    code, _, err = _run(["transfer", captures["root"] / "model.skops",
                         tmp_path / "reindexed.npz", "--out", out], capsys)
    assert code == 2 and not out.exists()
    assert "same counts but" not in err and "different connectivity" in _one_line_error(err)
    model = captures["model"]
    dropped = MeshSequence(novel.vertices, novel.faces[1:], name="holed")
    with pytest.raises(ValueError, match=r"face count 192 in the source mesh .*, 191 in this"):
        model.transfer(dropped)


def test_2_reordered_and_flipped_faces_are_the_same_topology(captures):
    novel, model = captures["novel"], captures["model"]
    rng = np.random.default_rng(1)
    faces = np.roll(novel.faces[rng.permutation(len(novel.faces))], 1, axis=1)[:, ::-1]
    same = MeshSequence(novel.vertices, faces, fps=novel.fps, name="reordered")
    np.testing.assert_allclose(model.transfer(same).vertices, model.transfer(novel).vertices,
                               atol=1e-9)


# ---------------------------------------------------------------- 3 missing frame


def test_3_missing_frame_is_named(captures, tmp_path, capsys):
    seq = MeshSequence(captures["novel"].vertices[:5], captures["novel"].faces, fps=25)
    save_sequence(seq, tmp_path / "five")
    (tmp_path / "five" / "frame_00002.obj").unlink()
    with pytest.raises(SequenceFormatError, match=r"says 5 frames .* 4 frame files; missing "
                                                  r"frame number 2$"):
        load_sequence(tmp_path / "five")
    code, _, err = _run(["transfer", captures["root"] / "model.skops", tmp_path / "five",
                         "--out", tmp_path / "out.npz"], capsys)
    assert code == 2 and "missing frame number 2" in _one_line_error(err)


# ------------------------------------------------------ 4 commands half-finish


def test_4_bad_outputs_are_refused_before_any_work(captures, tmp_path, capsys, monkeypatch):
    root = captures["root"]
    model, novel = root / "model.skops", root / "novel.npz"
    out = tmp_path / "out.npz"
    (tmp_path / "taken.png").write_bytes(b"mine")
    for preview in (tmp_path / "taken.png", tmp_path / "no" / "such" / "p.png"):
        code, stdout, err = _run(["transfer", model, novel, "--out", out,
                                  "--preview", preview], capsys)
        assert code == 2 and "--preview" in _one_line_error(err) and stdout == ""
        assert not out.exists()
    assert (tmp_path / "taken.png").read_bytes() == b"mine"
    code, stdout, err = _run(["transfer", model, novel, "--out", novel, "--overwrite"],
                             capsys)
    assert code == 2 and "an input" in _one_line_error(err)
    (tmp_path / "model.skops").write_bytes(b"mine")
    code, stdout, err = _run(["fit", root / "pairs.json", "--model",
                              tmp_path / "model.skops"], capsys)
    assert code == 2 and "fitting" not in stdout and "--overwrite" in _one_line_error(err)
    code, stdout, err = _run(["fit", root / "pairs.json", "--model",
                              tmp_path / "taken.png" / "m.skops"], capsys)
    assert code == 2 and "not a folder" in _one_line_error(err) and "fitting" not in stdout
    # an unwritable folder (simulated: the tests may run as root, who can write anywhere)
    real_access = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: Path(p) != tmp_path
                        and real_access(p, mode, **kw))
    code, stdout, err = _run(["transfer", model, novel, "--out", out], capsys)
    assert code == 2 and "not writable" in _one_line_error(err) and stdout == ""


# --------------------------------------------------------- 5 bad model file


def test_5_bad_model_files_give_one_line_naming_the_file(captures, tmp_path, capsys):
    good = (captures["root"] / "model.skops").read_bytes()
    bad = {"text.skops": b"hello, I am a text file\n", "empty.skops": b"",
           "truncated.skops": good[: len(good) // 3]}
    joblib_model = tmp_path / "m.joblib"
    save_model(captures["model"], joblib_model)
    bad["truncated.joblib"] = joblib_model.read_bytes()[:5000]
    for name, data in bad.items():
        (tmp_path / name).write_bytes(data)
        for trust in ([], ["--trust-model"]):
            code, _, err = _run(["transfer", tmp_path / name, captures["root"] / "novel.npz",
                                 "--out", tmp_path / "out.npz", *trust], capsys)
            line = _one_line_error(err)
            assert code == 2 and name in line, (name, trust, err)
    with pytest.raises(ModelFileError, match="empty"):
        load_model(tmp_path / "empty.skops")
    with pytest.raises(ModelFileError, match="truncated or damaged"):
        load_model(tmp_path / "truncated.joblib", trust=True)


# ------------------------------------------------------- 6 valid OBJ misread


def test_6_obj_with_tabs_bom_and_hidden_files(captures, tmp_path):
    seq = MeshSequence(captures["novel"].vertices[:3], captures["novel"].faces, fps=25)
    folder = save_sequence(seq, tmp_path / "frames")
    first = folder / "frame_00000.obj"
    text = first.read_text()
    messy = "\ufeff" + "\n".join(
        ("v\t" + line[2:].replace(" ", " \t") if line.startswith("v ") else
         "f\t\t" + line[2:].replace(" ", "\t") if line.startswith("f ") else line)
        for line in text.splitlines()) + "\n"
    first.write_text(messy, encoding="utf-8")
    (folder / "._frame_00000.obj").write_bytes(b"\x00\x05\x16\x07 resource fork")
    (folder / ".hidden.obj").write_text("v 0 0 0\n")
    back = load_sequence(folder)
    assert back.n_frames == 3
    np.testing.assert_array_equal(back.faces, seq.faces)
    np.testing.assert_array_equal(back.vertices, seq.vertices)


# ------------------------------------------------------- 7 killed saves leave files


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_7_killed_saves_are_cleaned_up_by_the_next_save(captures, tmp_path, monkeypatch):
    seq = MeshSequence(captures["novel"].vertices[:4], captures["novel"].faces, fps=25)
    # kill -9 after the temporary files are written, before they are renamed
    _killed_child(lambda: save_sequence(seq, tmp_path / "walk.pc2"), at_replace=1)
    _killed_child(lambda: save_sequence(seq, tmp_path / "walk.npz"), at_replace=1)
    _killed_child(lambda: save_sequence(seq, tmp_path / "walk"), at_replace=1)
    left = _temps(tmp_path)
    assert len(left) == 4 and all(name.endswith(".tmp") for name in left)  # as on main
    # a save in progress in another process (newer than this run) must not be touched
    busy = tmp_path / ".walk.npz.abcd1234.tmp"
    busy.write_bytes(b"in progress")
    monkeypatch.setattr(smio, "_RUN_STARTED", time.time())  # the next run starts now
    busy.touch()
    os.utime(busy, (time.time() + 60,) * 2)
    for target in ("walk.pc2", "walk.npz", "walk"):
        save_sequence(seq, tmp_path / target)
    assert _temps(tmp_path) == [busy.name]
    np.testing.assert_allclose(load_sequence(tmp_path / "walk.pc2").vertices, seq.vertices,
                               atol=1e-6)
    np.testing.assert_array_equal(load_sequence(tmp_path / "walk").vertices, seq.vertices)


def test_7_kill_while_swapping_a_folder_keeps_the_previous_sequence(captures, tmp_path,
                                                                     monkeypatch):
    old = MeshSequence(captures["novel"].vertices[:3], captures["novel"].faces, name="old")
    new = MeshSequence(captures["novel"].vertices[:5], captures["novel"].faces, name="new")
    save_sequence(old, tmp_path / "seq")
    # replace 1 moves the old folder aside, replace 2 would move the new one in
    _killed_child(lambda: save_sequence(new, tmp_path / "seq", overwrite=True), at_replace=2)
    assert not (tmp_path / "seq").exists()
    monkeypatch.setattr(smio, "_RUN_STARTED", time.time() + 1)
    with pytest.raises(FileExistsError):  # the previous sequence is back: not overwritten
        save_sequence(new, tmp_path / "seq")
    assert load_sequence(tmp_path / "seq").name == "old"
    save_sequence(new, tmp_path / "seq", overwrite=True)
    assert load_sequence(tmp_path / "seq").name == "new" and _temps(tmp_path) == []
    # killed after the swap, while deleting the previous sequence's files
    _killed_child(lambda: save_sequence(old, tmp_path / "seq", overwrite=True), at_replace=2,
                  patch=(Path, "unlink"))
    assert [name[-4:] for name in _temps(tmp_path)] == [".old"]
    assert load_sequence(tmp_path / "seq").name == "old"
    monkeypatch.setattr(smio, "_RUN_STARTED", time.time() + 1)
    save_sequence(new, tmp_path / "seq", overwrite=True)
    assert load_sequence(tmp_path / "seq").name == "new" and _temps(tmp_path) == []


# --------------------------------------------------- 8 .pc2 and .obj not replaced together


def test_8_kill_between_pc2_and_obj_renames_is_detected(captures, tmp_path, monkeypatch):
    faces = captures["novel"].faces
    old = MeshSequence(captures["novel"].vertices[:3], faces, fps=25, name="old")
    new = MeshSequence(captures["novel"].vertices[:6], faces, fps=50, name="new")
    save_sequence(old, tmp_path / "walk.pc2")
    _killed_child(lambda: save_sequence(new, tmp_path / "walk.pc2", overwrite=True),
                  at_replace=2)  # the new .pc2 is in place, the old .obj still beside it
    with pytest.raises(SequenceFormatError, match=r"walk\.pc2 and walk\.obj are not from "
                                                  r"the same save"):
        load_sequence(tmp_path / "walk.pc2")
    monkeypatch.setattr(smio, "_RUN_STARTED", time.time() + 1)
    save_sequence(new, tmp_path / "walk.pc2", overwrite=True)
    back = load_sequence(tmp_path / "walk.pc2")
    assert (back.n_frames, back.fps, back.name) == (6, 50, "new") and _temps(tmp_path) == []
    # a .pc2 and .obj written by an older version (no hash in the header) still load
    obj = tmp_path / "walk.obj"
    obj.write_text(re.sub(r"pc2=[0-9a-f]+ ", "", obj.read_text(), count=1))
    assert "pc2=" not in obj.read_text().splitlines()[0]
    assert load_sequence(tmp_path / "walk.pc2").fps == 50


# ---------------------------------------------------------------- 9 wrong exit codes


def test_9_user_errors_exit_2_internal_errors_exit_1(captures, tmp_path, capsys,
                                                     monkeypatch):
    root = captures["root"]
    model = root / "model.skops"
    code, _, err = _run(["transfer", model, tmp_path / "nope.npz", "--out",
                         tmp_path / "o.npz"], capsys)
    assert code == 2 and "nope.npz" in _one_line_error(err)
    spec = json.loads((root / "pairs.json").read_text())
    spec["pairs"][0]["keyposes"] = [[0, 0], [999, 999]]
    for pair in spec["pairs"]:
        for who in ("source", "target"):
            pair[who] = str(root / pair[who])
    (tmp_path / "bad_keys.json").write_text(json.dumps(spec))
    code, _, err = _run(["fit", tmp_path / "bad_keys.json", "--model", tmp_path / "m.skops"],
                        capsys)
    assert code == 2 and "out of range" in _one_line_error(err)
    (tmp_path / "o.npz").write_bytes(b"mine")
    code, _, err = _run(["transfer", model, root / "novel.npz", "--out", tmp_path / "o.npz"],
                        capsys)
    assert code == 2 and "exists" in _one_line_error(err)
    assert (tmp_path / "o.npz").read_bytes() == b"mine"

    def broken(self, *args, **kwargs):
        raise KeyError("a bug")

    monkeypatch.setattr(MotionTransfer, "transfer", broken)
    code, _, err = _run(["transfer", model, root / "novel.npz", "--out", tmp_path / "p.npz"],
                        capsys)
    assert code == 1 and "internal error: KeyError" in _one_line_error(err)


# ---------------------------------------------------------------- 10 weak messages


def test_10_text_file_named_npz_and_nan_through_the_api(captures, tmp_path):
    (tmp_path / "notes.npz").write_text("these are my notes\n")
    with pytest.raises(SequenceFormatError, match="not an .npz archive") as info:
        load_sequence(tmp_path / "notes.npz")
    assert "allow_pickle" not in str(info.value) and "notes.npz" in str(info.value)
    np.save(tmp_path / "array.npy", np.zeros(3))
    os.replace(tmp_path / "array.npy", tmp_path / "array.npz")
    with pytest.raises(SequenceFormatError, match=r"single \.npy array"):
        load_sequence(tmp_path / "array.npz")

    novel, model = captures["novel"], captures["model"]
    vertices = novel.vertices.copy()
    vertices[7, 4, 1] = np.nan
    with pytest.raises(ValueError, match=r"'holey'\), frame 7: vertex 4 is not finite"):
        model.transfer(MeshSequence(vertices, novel.faces, name="holey"))
    source = list(captures["source"])
    bad = source[1].vertices.copy()
    bad[3, 0, 0] = np.inf
    source[1] = MeshSequence(bad, source[1].faces, name="src1")
    with pytest.raises(ValueError, match=r"source_sequences\[1\] \('src1'\), frame 3: vertex 0"):
        MotionTransfer(n_components=3).fit(source, captures["target"],
                                           [np.array(KEYPOSES)] * 2)
