"""The command line on captures as a user has them: folders of OBJ and PLY frames with no
``sequence.json`` (a capture studio's export), segmentations and pairs as JSON files.

Each test reproduces what a new user met following the README (failing before its fix).
The subjects are small tube meshes (98 and 142 vertices), so a fit takes a fraction of a
second.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from _tube import bend_sequence, three_part_tube

from sklmotion.cli import main
from sklmotion.io import SIDECAR_NAME, load_sequence, save_sequence
from sklmotion.persistence import load_model
from sklmotion.sequence import MeshSequence

KEYPOSES = [[0, 0], [12, 24], [23, 46]]


def _export(sequence: MeshSequence, folder, fmt: str) -> None:
    """Frames as a capture tool writes them: one mesh file each, no sidecar."""
    save_sequence(sequence, folder, format=fmt)
    (folder / SIDECAR_NAME).unlink()


def _segmentation_json(seg) -> dict:
    return {"parents": seg.parents,
            "curves": {c: [a.tolist(), b.tolist()] for c, (a, b) in seg.loops.items()}}


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    """Source "dan" at 25 fps as OBJ frames, target "thomas" at 50 fps as PLY frames
    (twice as many frames per motion), two training motions, a novel motion of each."""
    root = tmp_path_factory.mktemp("captures")
    vs, fs, seg_s = three_part_tube(12, 8)
    vt, ft, seg_t = three_part_tube(15, 9)
    for who in ("dan", "thomas"):
        (root / who).mkdir()
    pairs = []
    for k, motion in enumerate(("walk", "run", "duck")):
        source = MeshSequence(bend_sequence(vs, 24, k), fs, fps=25, name=motion)
        target = MeshSequence(bend_sequence(vt, 48, 10 + k), ft, fps=50, name=motion)
        _export(source, root / "dan" / motion, "obj")
        _export(target, root / "thomas" / motion, "ply")
        if motion != "duck":
            pairs.append({"source": f"dan/{motion}", "target": f"thomas/{motion}",
                          "keyposes": KEYPOSES})
    for who, seg in (("dan", seg_s), ("thomas", seg_t)):
        (root / f"{who}_parts.json").write_text(json.dumps(_segmentation_json(seg)))
    spec = {"pairs": pairs, "source_segmentation": "dan_parts.json",
            "target_segmentation": "thomas_parts.json", "source_fps": 25, "target_fps": 50}
    (root / "train_pairs.json").write_text(json.dumps(spec))
    assert main(["fit", str(root / "train_pairs.json"), "--model",
                 str(root / "model.skops"), "--n-components", "3"]) == 0
    return root


def _run(args, capsys):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def test_inspect_reads_the_skops_model_that_fit_writes(captures, capsys):
    root = captures
    code, out, err = _run(["inspect", root / "model.skops", root / "dan" / "duck",
                           root / "thomas" / "duck", "--truth-fps", "50", "--scale", "1000",
                           "--unit", "mm"], capsys)
    assert code == 0, err
    assert "corrected" in out and "limb placement share" in out


def test_frame_rates_of_captures_that_store_none_come_from_the_pairs_file(captures, capsys,
                                                                           tmp_path):
    root = captures
    assert load_model(root / "model.skops").target_fps_ == 50.0
    spec = json.loads((root / "train_pairs.json").read_text())
    del spec["target_fps"]
    spec["pairs"][1]["target_fps"] = 50  # a pair's own frame rate wins over the default
    spec = {**spec, "pairs": [{**p, "source": f"{root}/{p['source']}",
                               "target": f"{root}/{p['target']}"} for p in spec["pairs"]],
            "source_segmentation": str(root / "dan_parts.json"),
            "target_segmentation": str(root / "thomas_parts.json")}
    pairs = tmp_path / "pairs.json"
    pairs.write_text(json.dumps(spec))
    code, out, err = _run(["fit", pairs, "--model", tmp_path / "m.skops",
                           "--n-components", "3"], capsys)
    assert code == 0, err
    # the first pair's target is assumed 25 fps: said once, naming the folder and the key
    notes = [line for line in err.splitlines() if line.startswith("note:")]
    assert len(notes) == 1 and "thomas/walk" in notes[0] and "25 fps" in notes[0]
    assert '"target_fps"' in notes[0] and "source 25 fps, target 25 fps" in out
    for bad in ("fast", 0, -25, True):
        pairs.write_text(json.dumps({**spec, "target_fps": bad}))
        code, _, err = _run(["fit", pairs, "--model", tmp_path / "m2.skops"], capsys)
        assert code == 2 and "target_fps must be a positive number" in err
    assert not (tmp_path / "m2.skops").exists()


def test_transfer_fps_sets_the_input_frame_rate(captures, capsys, tmp_path):
    root = captures
    args = ["transfer", root / "model.skops", root / "dan" / "duck"]
    code, out, err = _run(args + ["--out", tmp_path / "a.npz"], capsys)
    assert code == 0 and "dan/duck stores no frame rate" in err and "--fps" in err
    code, out, err = _run(args + ["--out", tmp_path / "b.npz", "--fps", "50"], capsys)
    assert code == 0 and "note:" not in err and "at 50 fps" in out
    assert load_sequence(tmp_path / "b.npz").fps == 50.0
    for bad in ("0", "-1", "nan", "x"):
        code, _, err = _run(args + ["--out", tmp_path / "c.npz", "--fps", bad], capsys)
        assert code == 2 and "--fps" in err and "positive" in err


def test_inspect_maps_frames_by_the_given_frame_rates(captures, capsys, tmp_path):
    root = captures
    n = load_sequence(root / "dan" / "duck").n_frames
    np.savetxt(tmp_path / "map.txt", 2 * np.arange(n))  # 25 fps source, 50 fps truth
    args = ["inspect", root / "model.skops", root / "dan" / "duck", root / "thomas" / "duck"]
    code, by_rate, err = _run(args + ["--fps", "25", "--truth-fps", "50"], capsys)
    assert code == 0 and "note:" not in err
    code, by_map, _ = _run(args + ["--frame-map", tmp_path / "map.txt", "--fps", "25",
                                   "--truth-fps", "50"], capsys)
    assert code == 0
    note = "frame map: by the frame rates (25 -> 50 fps; the input lasts 0.96 s, the truth 0.96 s)"
    assert by_rate.splitlines()[-1].startswith(note) and "--frame-map" in by_rate
    assert by_rate.splitlines()[:-1] == by_map.splitlines()
    # without the rates: the input assumed 25 fps, the truth at the model's target rate
    code, assumed, err = _run(args, capsys)
    assert "dan/duck stores no frame rate; assuming 25 fps" in err
    assert ("thomas/duck stores no frame rate; assuming 50 fps, the target's in the "
            "model's training captures (give --truth-fps") in err
    assert code == 0 and assumed == by_rate


@pytest.mark.parametrize("keypose, who, frame", [([30, 46], "source", 30),
                                                  ([23, 48], "target", 48),
                                                  ([-1, 0], "source", -1)])
def test_keypose_out_of_range_names_the_file_the_entry_and_the_capture(
        captures, capsys, tmp_path, keypose, who, frame):
    root = captures
    spec = json.loads((root / "train_pairs.json").read_text())
    spec["pairs"][1]["keyposes"] = [[0, 0], keypose]
    pairs = root / "bad_keyposes.json"
    pairs.write_text(json.dumps(spec))
    code, _, err = _run(["fit", pairs, "--model", tmp_path / "m.skops"], capsys)
    folder, n = ("dan/run", 24) if who == "source" else ("thomas/run", 48)
    assert code == 2
    assert (f"{pairs}: pairs[1].keyposes[1] {keypose}: {who} frame {frame} is out of range; "
            f"{folder} has {n} frames (0 to {n - 1}: frames count from 0") in err
    assert not (tmp_path / "m.skops").exists()


def test_transfer_writes_ply_frames_with_format_and_says_so_for_a_mesh_suffix(
        captures, capsys, tmp_path):
    root = captures
    args = ["transfer", root / "model.skops", root / "dan" / "duck", "--fps", "25"]
    code, _, err = _run(args + ["--out", tmp_path / "duck.ply"], capsys)
    assert code == 2 and "give a folder path and --format ply" in err and "format=" not in err
    code, _, err = _run(args + ["--out", tmp_path / "duck", "--format", "ply"], capsys)
    assert code == 0, err
    files = sorted(p.name for p in (tmp_path / "duck").iterdir())
    assert files[0] == "frame_00000.ply" and files[-1] == SIDECAR_NAME
    back = load_sequence(tmp_path / "duck")
    assert back.n_frames == 24 and back.n_vertices == 15 * 9 + 2
    code, _, err = _run(args + ["--out", tmp_path / "d.npz", "--format", "pc2"], capsys)
    assert code == 2 and "does not match the suffix" in err


@pytest.mark.parametrize("name", ["preview.jpg", "preview.pdf", "preview"])
def test_a_preview_not_named_png_is_refused_before_any_work(captures, capsys, tmp_path, name):
    root = captures
    code, out, err = _run(["transfer", root / "model.skops", root / "dan" / "duck", "--out",
                           tmp_path / "duck.npz", "--preview", tmp_path / name], capsys)
    assert code == 2 and f"--preview {tmp_path / name}" in err and ".png" in err
    assert list(tmp_path.iterdir()) == [] and out == ""


def test_fit_prints_the_up_axis_it_found_and_up_axis_sets_it(captures, capsys, tmp_path):
    root = captures
    args = ["fit", root / "train_pairs.json", "--n-components", "3"]
    code, out, err = _run(args + ["--model", tmp_path / "auto.skops"], capsys)
    found = load_model(tmp_path / "auto.skops").placement_.source_up_
    assert code == 0 and abs(found[2]) == 1.0  # the tubes stand along z
    sign = "+" if found[2] > 0 else "-"
    assert f"up axis: source {sign}z, target " in out and "--up-axis to set it" in out
    auto = load_model(tmp_path / "auto.skops").placement_
    assert (f"along the path of the {auto.root_point_}, started by the {auto.start_point_}"
            in out)
    code, out, err = _run(args + ["--model", tmp_path / "y.skops", "--up-axis=-y"], capsys)
    assert code == 0, err
    placement = load_model(tmp_path / "y.skops").placement_
    assert placement.source_up_.tolist() == placement.target_up_.tolist() == [0, -1, 0]
    assert "up axis: source -y, target -y (given)" in out
    code, _, err = _run(args + ["--model", tmp_path / "w.skops", "--up-axis", "w"], capsys)
    assert code == 2 and "--up-axis: must be x, y or z" in err
    assert not (tmp_path / "w.skops").exists()


def _seg_file(root, name: str, spec) -> str:
    (root / name).write_text(json.dumps(spec))
    return name


@pytest.mark.parametrize("case", ["mixed_meshes", "one_segmentation", "other_segmentation",
                                  "curves_not_pairs", "curves_not_a_dict"])
def test_bad_pairs_files_name_the_file_and_the_entry(captures, capsys, tmp_path, case):
    root = captures
    spec = json.loads((root / "train_pairs.json").read_text())
    dan = json.loads((root / "dan_parts.json").read_text())
    expected = {
        "mixed_meshes": "pairs[1].source thomas/run has 137 vertices, pairs[0].source "
                        "dan/walk has 98: every source capture must be one mesh",
        "one_segmentation": "source_segmentation is given but not target_segmentation",
        "other_segmentation": "source_segmentation ",
        "curves_not_pairs": "source_segmentation: curves['top'] must be [parent-side loop, "
                            "child-side loop]",
        "curves_not_a_dict": "source_segmentation: 'curves' must map each limb",
    }[case]
    if case == "mixed_meshes":
        spec["pairs"][1]["source"] = "thomas/run"
    elif case == "one_segmentation":
        del spec["target_segmentation"]
    elif case == "other_segmentation":  # the target's loops on the source mesh
        spec["source_segmentation"] = "thomas_parts.json"
        expected += f"{root / 'thomas_parts.json'}: "
    elif case == "curves_not_pairs":
        dan["curves"]["top"] = dan["curves"]["top"][0]
        spec["source_segmentation"] = _seg_file(root, "bad_parts.json", dan)
        expected = expected.replace("source_segmentation",
                                    f"source_segmentation {root / 'bad_parts.json'}")
    else:
        spec["source_segmentation"] = {**dan, "curves": [1, 2]}
    pairs = root / f"bad_{case}.json"
    pairs.write_text(json.dumps(spec))
    code, _, err = _run(["fit", pairs, "--model", tmp_path / "m.skops"], capsys)
    assert code == 2 and f"{pairs}: " in err and expected in err, err
    assert not (tmp_path / "m.skops").exists()


@pytest.mark.parametrize("entries, message", [
    ("0 1 2", "3 entries; it needs one target frame per source frame ({duck} has 24)"),
    ("0 " * 23 + "47.5", "entry 23 is 47.5, not a frame of the truth (48 frames: 0 to "
     "47); 1 entries lie less than a frame outside, as when the capture stops just before "
     "the map ends: clip the map to [0, 47]"),
    ("0 " * 23 + "48", "entry 23 is 48, not a frame of the truth (48 frames: 0 to 47)\n"),
    ("nan " + "0 " * 23, "entry 0 is nan, not a frame of the truth (48 frames: 0 to 47)\n"),
    ("0 x", "cannot read it"),
], ids=["short", "just_beyond_the_truth", "beyond_the_truth", "nan", "not_numbers"])
def test_inspect_names_a_bad_frame_map(captures, capsys, tmp_path, entries, message):
    root = captures
    (tmp_path / "map.txt").write_text(entries.replace(" ", "\n"))
    code, _, err = _run(["inspect", root / "model.skops", root / "dan" / "duck",
                         root / "thomas" / "duck", "--frame-map", tmp_path / "map.txt"], capsys)
    assert code == 2
    assert f"--frame-map {tmp_path / 'map.txt'}: " + message.format(
        duck=root / "dan" / "duck") in err, err


def test_inspect_names_a_truth_on_another_mesh(captures, capsys):
    root = captures
    code, _, err = _run(["inspect", root / "model.skops", root / "dan" / "duck",
                         root / "dan" / "run"], capsys)
    assert code == 2
    assert (f"{root / 'dan' / 'run'}: the truth is not on the target mesh of "
            f"{root / 'model.skops'} (98 vertices and 192 faces; the target has 137 and "
            "270)") in err, err


def test_pictures_without_matplotlib_are_refused_before_any_work(captures, capsys, tmp_path,
                                                                 monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if the 'plot' extra is missing
    root = captures
    code, _, err = _run(["transfer", root / "model.skops", root / "dan" / "duck", "--out",
                         tmp_path / "duck.npz", "--preview", tmp_path / "duck.png"], capsys)
    assert code == 2 and "--preview draws pictures" in err and "sklmotion[plot]" in err
    code, out, err = _run(["demo", "--out", tmp_path / "demo", "--quick"], capsys)
    assert code == 2 and "the demo draws pictures" in err and out == ""
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where, key, hint", [
    ("top", "target_segmenation", "did you mean 'target_segmentation'?"),
    ("pair", "keypose", "did you mean 'keyposes'?"),
    ("top", "comment", None),
])
def test_a_misspelt_pairs_file_key_is_refused(captures, capsys, tmp_path, where, key, hint):
    root = captures
    spec = json.loads((root / "train_pairs.json").read_text())
    if where == "top":
        spec[key] = spec.pop("target_segmentation") if "segmen" in key else "x"
    else:
        spec["pairs"][0][key] = [[0, 0]]
    pairs = root / f"misspelt_{key}.json"
    pairs.write_text(json.dumps(spec))
    code, _, err = _run(["fit", pairs, "--model", tmp_path / "m.skops"], capsys)
    prefix = f"{pairs}: " if where == "top" else f"{pairs}: pairs[0]: "
    assert code == 2 and f"{prefix}unknown key {key!r}" in err, err
    assert hint is None or hint in err
    assert not (tmp_path / "m.skops").exists()


@pytest.mark.parametrize("option, value, message", [
    ("--n-components", "0", "must be at least 1"), ("--seed", "-1", "must be at least 0"),
    ("--n-jobs", "0", "must be a non-zero integer"),
    ("--n-components", "2.5", "must be an integer"),
])
def test_bad_fit_options_are_named_before_any_work(captures, capsys, tmp_path, option, value,
                                                   message):
    root = captures
    code, out, err = _run(["fit", root / "train_pairs.json", "--model", tmp_path / "m.skops",
                           f"{option}={value}"], capsys)
    assert code == 2 and f"argument {option}: {message}" in err and out == ""


def test_warnings_show_once_on_one_line(captures, capsys, tmp_path, monkeypatch):
    import warnings

    from sklmotion.transfer import MotionTransfer

    original = MotionTransfer.transfer

    def warning_transfer(self, *args, **kwargs):
        for _ in range(3):
            warnings.warn("part 'torso': 4 triangles\nwere degenerate", UserWarning,
                          stacklevel=1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(MotionTransfer, "transfer", warning_transfer)
    root = captures
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        before = warnings.showwarning
        code, _, err = _run(["transfer", root / "model.skops", root / "dan" / "duck",
                             "--fps", "25", "--out", tmp_path / "duck.npz"], capsys)
        assert warnings.showwarning is before  # the command put it back
    assert code == 0
    assert err.splitlines() == ["sklmotion transfer: warning: UserWarning: part 'torso': 4 "
                                "triangles were degenerate"]


def test_python_dash_m_sklmotion_runs_the_command():
    import subprocess

    done = subprocess.run([sys.executable, "-m", "sklmotion", "transfer", "--help"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "usage: sklmotion transfer" in done.stdout


def test_pairs_and_segmentation_files_saved_with_a_byte_order_mark_load(captures, capsys,
                                                                         tmp_path):
    """Windows editors save UTF-8 JSON with a byte order mark."""
    root = captures
    for name in ("train_pairs.json", "dan_parts.json"):
        text = (root / name).read_text(encoding="utf-8")
        (root / f"bom_{name}").write_text("\ufeff" + text, encoding="utf-8")
    spec = json.loads((root / "bom_train_pairs.json").read_text(encoding="utf-8-sig"))
    spec["source_segmentation"] = "bom_dan_parts.json"
    (root / "bom_train_pairs.json").write_text("\ufeff" + json.dumps(spec), encoding="utf-8")
    code, _, err = _run(["fit", root / "bom_train_pairs.json", "--model", tmp_path / "m.skops",
                         "--n-components", "3"], capsys)
    assert code == 0, err


def test_a_binary_file_given_as_the_pairs_file_is_named(captures, capsys, tmp_path):
    root = captures
    code, _, err = _run(["fit", root / "model.skops", "--model", tmp_path / "m.skops"], capsys)
    assert code == 2 and f"{root / 'model.skops'} is not a JSON text file" in err


def test_an_input_storing_no_frame_rate_is_taken_at_the_training_source_rate(
        captures, capsys, tmp_path):
    """A model fitted on 30 fps source folders transferred a folder of the same studio at
    25 fps (the loader's default): the output's header said 25 fps and the placed travel
    moved (1 cm on a realistic 3 s motion)."""
    root = captures
    spec = json.loads((root / "train_pairs.json").read_text())
    spec = {**spec, "source_fps": 30,
            "pairs": [{**p, "source": f"{root}/{p['source']}", "target": f"{root}/{p['target']}"}
                      for p in spec["pairs"]],
            "source_segmentation": str(root / "dan_parts.json"),
            "target_segmentation": str(root / "thomas_parts.json")}
    (tmp_path / "pairs.json").write_text(json.dumps(spec))
    code, _, err = _run(["fit", tmp_path / "pairs.json", "--model", tmp_path / "m.skops",
                         "--n-components", "3"], capsys)
    assert code == 0, err
    args = ["transfer", tmp_path / "m.skops", root / "dan" / "duck"]
    code, out, err = _run(args + ["--out", tmp_path / "a.npz"], capsys)
    assert code == 0, err
    assert "assuming 30 fps, the source's in the model's training captures" in err
    assert "at 30 fps" in out and load_sequence(tmp_path / "a.npz").fps == 30.0
    code, _, err = _run(args + ["--out", tmp_path / "b.npz", "--fps", "30"], capsys)
    assert code == 0 and "note:" not in err
    np.testing.assert_array_equal(load_sequence(tmp_path / "a.npz").vertices,
                                  load_sequence(tmp_path / "b.npz").vertices)
    code, out, err = _run(["inspect", tmp_path / "m.skops", root / "dan" / "duck",
                           root / "thomas" / "duck"], capsys)
    assert code == 0, err
    assert "assuming 30 fps, the source's" in err and "(30 -> 50 fps" in out


def test_fit_help_describes_the_pairs_file(capsys):
    """`sklmotion fit --help` only pointed at a Python function for the file it reads."""
    assert main(["fit", "--help"]) == 0
    out = capsys.readouterr().out
    for needed in ('"keyposes": [[3, 11]', "frames counted from 0", "source_fps",
                   "sklmotion segment", "--up-axis", "source_rest"):
        assert needed in out


def test_a_missing_capture_names_the_entry_and_what_paths_are_relative_to(
        captures, capsys, tmp_path, monkeypatch):
    """A pairs file moved out of the captures' folder: the paths still existed from the
    working directory, and the error named only the path."""
    root = captures
    monkeypatch.chdir(root)  # dan/walk exists from here, not beside the pairs file
    spec = json.loads((root / "train_pairs.json").read_text())
    spec["source_segmentation"] = str(root / "dan_parts.json")
    spec["target_segmentation"] = str(root / "thomas_parts.json")
    (tmp_path / "pairs.json").write_text(json.dumps(spec))
    code, _, err = _run(["fit", tmp_path / "pairs.json", "--model", tmp_path / "m.skops"],
                        capsys)
    assert code == 2
    assert "pairs[0].source 'dan/walk': no such file or folder" in err
    assert f"relative to its folder, {tmp_path.resolve()}" in err


@pytest.mark.parametrize("command", ["transfer", "inspect"])
def test_a_motion_of_the_target_subject_given_as_input_is_named_as_such(captures, capsys,
                                                                        tmp_path, command):
    """Was "sequence 'duck' has 142 vertices; the source subject ... has 98": neither the
    path given nor that it is the other subject's capture."""
    root = captures
    args = [command, root / "model.skops", root / "thomas" / "duck"]
    args += [root / "thomas" / "duck"] if command == "inspect" else ["--out", tmp_path / "o.npz"]
    code, _, err = _run(args, capsys)
    assert code == 2
    assert f"{root / 'thomas' / 'duck'} is a motion of the target subject" in err
    assert "give a motion of the source subject (98 vertices)" in err
    assert not (tmp_path / "o.npz").exists()


def test_fit_says_how_it_read_captures_in_millimetres(captures, capsys, tmp_path):
    """The model brings millimetre captures to metres (unit_scale); fit says so, and a
    transfer of the same subject in millimetres is accepted and comes out in millimetres
    (the size check compares sizes in the training captures' units)."""
    root = captures
    spec = json.loads((root / "train_pairs.json").read_text())
    pairs = []
    for k, pair in enumerate(spec["pairs"]):
        for who in ("source", "target"):
            seq = load_sequence(root / pair[who], fps=spec[f"{who}_fps"])
            mm = MeshSequence(seq.vertices * 1000, seq.faces, fps=seq.fps)
            save_sequence(mm, tmp_path / f"{who}{k}.npz")
        pairs.append({**pair, "source": f"source{k}.npz", "target": f"target{k}.npz"})
    for who in ("dan", "thomas"):
        (tmp_path / f"{who}_parts.json").write_text((root / f"{who}_parts.json").read_text())
    (tmp_path / "pairs.json").write_text(json.dumps({**spec, "pairs": pairs}))
    code, out, err = _run(["fit", tmp_path / "pairs.json", "--model", tmp_path / "m.skops",
                           "--n-components", "3"], capsys)
    assert code == 0, err
    assert "source captures read as millimetres: the model works on them times 0.001" in out
    assert "target captures read as millimetres" in out
    duck = load_sequence(root / "dan" / "duck", fps=25)
    save_sequence(MeshSequence(duck.vertices * 1000, duck.faces, fps=25), tmp_path / "mm.npz")
    code, _, err = _run(["transfer", tmp_path / "m.skops", tmp_path / "mm.npz", "--out",
                         tmp_path / "o.npz"], capsys)
    assert code == 0, err
    height = np.ptp(load_sequence(tmp_path / "o.npz").vertices[0], axis=0).max()
    assert height > 100  # millimetres, as the target captures
    code, out, err = _run(["fit", root / "train_pairs.json", "--model", tmp_path / "m2.skops",
                           "--n-components", "3"], capsys)
    assert code == 0 and "read as" not in out  # the tubes, in metres, are left as they are
    code, _, err = _run(["transfer", tmp_path / "m.skops", root / "dan" / "duck", "--out",
                         tmp_path / "o2.npz"], capsys)
    assert code == 2 and "times the size of the source captures" in err


@pytest.mark.parametrize("keyposes, message", [
    ([], "pairs[0].keyposes is empty: give at least one"),
    ([[0, 0], [12.5, 24]], "pairs[0].keyposes[1] [12.5, 24.0]: frames are whole numbers"),
    ([[0, 0], [12, 24, 3]], "pairs[0].keyposes must be a list of [source frame, target"),
    ([{"source": 0, "target": 0}], "pairs[0].keyposes must be a list of [source frame"),
], ids=["empty", "fractional", "ragged", "objects"])
def test_bad_keyposes_are_named(captures, capsys, tmp_path, keyposes, message):
    root = captures
    spec = json.loads((root / "train_pairs.json").read_text())
    spec["pairs"][0]["keyposes"] = keyposes
    pairs = root / "bad_keyposes.json"
    pairs.write_text(json.dumps(spec))
    code, _, err = _run(["fit", pairs, "--model", tmp_path / "m.skops"], capsys)
    assert code == 2 and message in err, err


def test_keyposes_written_as_whole_floats_are_frame_indices(captures, tmp_path):
    """Some tools write every JSON number as 12.0; such keyposes were refused."""
    from sklmotion.cli import load_pairs_file

    root = captures
    spec = json.loads((root / "train_pairs.json").read_text())
    spec["pairs"][0]["keyposes"] = [[float(a), float(b)] for a, b in KEYPOSES]
    pairs = root / "float_keyposes.json"
    pairs.write_text(json.dumps(spec))
    keys = load_pairs_file(pairs)["keyposes"][0]
    assert keys.dtype.kind == "i"
    np.testing.assert_array_equal(keys, KEYPOSES)


def test_an_input_in_another_unit_than_the_training_captures_is_refused(captures, capsys,
                                                                       tmp_path):
    """The source's duck exported in millimetres for a model fitted in metres passed
    every check (same mesh) and came out as garbage."""
    root = captures
    duck = load_sequence(root / "dan" / "duck", fps=25)
    save_sequence(MeshSequence(duck.vertices * 1000, duck.faces, fps=25), tmp_path / "mm.npz")
    code, _, err = _run(["transfer", root / "model.skops", tmp_path / "mm.npz", "--out",
                         tmp_path / "o.npz"], capsys)
    assert code == 2 and "times the size of the source captures" in err
    ratio = float(err.split(" is ")[1].split(" times")[0])
    assert 500 < ratio < 2000  # the longest extent against the training height
    assert "another unit" in err and not (tmp_path / "o.npz").exists()
