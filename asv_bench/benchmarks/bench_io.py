"""asv benchmarks: reading one OBJ frame, sklmotion's reader against trimesh's.

A capture is a folder of OBJ frames, so loading a training set reads thousands of them.
The frame is a synthetic body of 5000 vertices written by ``save_sequence`` (17
significant digits, as captures are often exported), once as plain ``f a b c`` triangles
and once with ``f a/t/n`` corners. ``reader="trimesh"`` is ``trimesh.load(...,
process=False)``, the peer (it can reorder vertices of files with texture seams, which is
why sklmotion parses OBJ itself).
"""

import tempfile
from pathlib import Path

READERS = ["sklmotion", "trimesh"]
CORNERS = ["plain", "v/vt/vn"]


class ObjFrame:
    params = (READERS, CORNERS)
    param_names = ["reader", "corners"]

    def setup(self, reader, corners):
        from sklmotion import MeshSequence
        from sklmotion.datasets import make_subject
        from sklmotion.io import save_sequence

        subject = make_subject(n_vertices=5000, random_state=0)
        self.dir = tempfile.TemporaryDirectory()
        folder = save_sequence(MeshSequence(subject.vertices[None], subject.faces, fps=25),
                               Path(self.dir.name) / "frames", format="obj")
        self.path = next(Path(folder).glob("*.obj"))
        text = self.path.read_text()
        if corners != "plain":
            text = "vt 0 0\nvn 0 0 1\n" + "\n".join(
                "f " + " ".join(f"{i}/1/1" for i in line.split()[1:])
                if line.startswith("f ") else line for line in text.splitlines()) + "\n"
        self.path.write_text(text)

    def teardown(self, reader, corners):
        self.dir.cleanup()

    def time_read(self, reader, corners):
        if reader == "sklmotion":
            from sklmotion.io import read_mesh

            read_mesh(self.path)
        else:
            import trimesh

            trimesh.load(str(self.path), process=False)
