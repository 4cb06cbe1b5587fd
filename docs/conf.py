"""Sphinx configuration of the sklmotion documentation.

Build: ``sphinx-build -W -b html docs docs/_build``. The example gallery is built from
``examples/``; ``SKLMOTION_DOCS_GALLERY`` chooses how much of it runs:

- ``quick`` (default): only the fast examples run (:data:`QUICK_EXAMPLES`, about a minute
  in all); the others are rendered as code without output.
- ``all``: every ``plot_*`` example runs (several minutes).
- ``none``: nothing runs (``plot_gallery = False``); pages show the code only.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

import sklmotion  # noqa: E402

project = "sklmotion"
author = "sklmotion developers"
copyright = "2026, sklmotion developers"  # noqa: A001
release = sklmotion.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
    "myst_parser",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "auto_examples/*.ipynb", "auto_examples/*.py",
                    "auto_examples/*.zip", "auto_examples/*.md5", "**.codeobj.json"]
templates_path = ["_templates"]

html_theme = "pydata_sphinx_theme"
html_title = f"sklmotion {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
}
html_static_path: list[str] = []

autosummary_generate = True
autodoc_default_options = {"members": True, "inherited-members": False}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# The build needs no network (no intersphinx).
suppress_warnings = ["config.cache"]

myst_heading_anchors = 3

# --------------------------------------------------------------------------- gallery
QUICK_EXAMPLES = ("plot_dataset.py", "plot_correspondence.py", "plot_mirror.py")
_gallery = os.environ.get("SKLMOTION_DOCS_GALLERY", "quick")
if _gallery not in ("quick", "all", "none"):
    raise ValueError(f"SKLMOTION_DOCS_GALLERY must be quick, all or none; got {_gallery!r}")
_pattern = {"quick": "/(" + "|".join(re.escape(n) for n in QUICK_EXAMPLES) + ")$",
            "all": r"/plot_", "none": r"/plot_"}[_gallery]

# Arguments the command-line examples run with in the gallery ("{out}": PNG_OUT), and the
# pictures they write to files (not matplotlib figures) that their page shows.
EXAMPLE_ARGV = {
    "plot_dataset.py": ["{out}/plot_dataset.png", "--overwrite"],
    "plot_mirror.py": ["{out}/plot_mirror.png", "--overwrite"],
    "plot_correspondence.py": ["--output", "{out}/plot_correspondence.png", "--overwrite"],
    "plot_learning_curves.py": ["--quick", "--output", "{out}/plot_learning_curves.png",
                                "--overwrite"],
    "plot_error_budget.py": ["--output", "{out}/plot_error_budget.png", "--overwrite"],
    "plot_world_placement.py": ["--output", "{out}/plot_world_placement.png", "--overwrite"],
}
EXAMPLE_PICTURES = {"plot_dataset.py": ["plot_dataset.png"], "plot_mirror.py": ["plot_mirror.png"]}
PNG_OUT = HERE / "_build" / "example_pictures"


def reset_argv(gallery_conf, script_vars):
    PNG_OUT.mkdir(parents=True, exist_ok=True)
    name = Path(script_vars["src_file"]).name
    return [a.replace("{out}", str(PNG_OUT)) for a in EXAMPLE_ARGV.get(name, [])]


def written_png_scraper(block, block_vars, gallery_conf):
    """Embed the PNG files an example wrote (``EXAMPLE_PICTURES``) in its page."""
    import shutil

    from sphinx_gallery.scrapers import figure_rst

    name = Path(block_vars["src_file"]).name
    paths = []
    for png in (PNG_OUT / p for p in EXAMPLE_PICTURES.get(name, [])):
        if png.exists():
            target = next(block_vars["image_path_iterator"])
            shutil.move(str(png), target)
            paths.append(target)
    return figure_rst(paths, gallery_conf["src_dir"])


sphinx_gallery_conf = {
    "examples_dirs": str(ROOT / "examples"),
    "gallery_dirs": "auto_examples",
    "filename_pattern": _pattern,
    "ignore_pattern": r"__init__\.py",
    "plot_gallery": _gallery != "none",
    "reset_argv": reset_argv,
    "image_scrapers": ("matplotlib", written_png_scraper),
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
}


# --------------------------------------------------------------------------- API pages
def _public_modules() -> list:
    mods = [sklmotion]
    for info in pkgutil.walk_packages(sklmotion.__path__, "sklmotion."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        mods.append(importlib.import_module(info.name))
    return [m for m in mods if getattr(m, "__all__", None)]


def _is_documentable(obj) -> bool:
    return inspect.isclass(obj) or inspect.isfunction(obj)


def _is_private_module(name: str) -> bool:
    return any(part.startswith("_") for part in name.split("."))


def write_api_reference() -> None:
    """``docs/api/index.rst``: one autosummary table per public module, from ``__all__``.

    Each object is documented once, in the public module that defines it (or, for objects
    defined in private modules, the first public module re-exporting it); the package
    namespace table links to those pages.
    """
    modules = _public_modules()
    owner: dict[int, str] = {}
    for mod in modules[1:]:  # pass 1: defined here
        for name in mod.__all__:
            obj = getattr(mod, name)
            if _is_documentable(obj) and obj.__module__ == mod.__name__:
                owner.setdefault(id(obj), f"{mod.__name__}.{name}")
    for mod in modules[1:]:  # pass 2: re-exported from a private module
        for name in mod.__all__:
            obj = getattr(mod, name)
            if _is_documentable(obj) and _is_private_module(obj.__module__):
                owner.setdefault(id(obj), f"{mod.__name__}.{name}")
    lines = [
        "API reference",
        "=============",
        "",
        "Generated from the ``__all__`` of every public module. Everything in the top-level",
        "``sklmotion`` namespace is documented in the module that defines it.",
        "",
        "``sklmotion``",
        "-------------",
        "",
        ".. module:: sklmotion",
        "",
        ".. list-table::",
        "   :widths: 30 70",
        "",
    ]
    top_only = []  # exported only by the package namespace: documented there
    for name in sklmotion.__all__:
        obj = getattr(sklmotion, name)
        if id(obj) in owner:
            summary = (inspect.getdoc(obj) or "").split("\n\n")[0].replace("\n", " ")
            lines += [f"   * - :obj:`~{owner[id(obj)]}`", f"     - {summary}"]
        elif _is_documentable(obj):
            top_only.append(name)
    lines.append("")
    if top_only:
        lines += [".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
        lines += [f"   {n}" for n in top_only]
        lines.append("")
    for mod in modules[1:]:
        names = [n for n in mod.__all__
                 if _is_documentable(getattr(mod, n))
                 and owner.get(id(getattr(mod, n))) == f"{mod.__name__}.{n}"]
        if not names:
            continue
        title = f"``{mod.__name__}``"
        lines += [title, "-" * len(title), "", f".. automodule:: {mod.__name__}",
                  "   :no-members:", "", f".. currentmodule:: {mod.__name__}", "",
                  ".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
        lines += [f"   {n}" for n in names]
        lines.append("")
    out = HERE / "api" / "index.rst"
    out.parent.mkdir(exist_ok=True)
    text = "\n".join(lines) + "\n"
    if not out.exists() or out.read_text() != text:
        out.write_text(text)


def skip_foreign_members(app, what, name, obj, skip, options):
    """Document only members written in sklmotion (not sklearn's inherited helpers)."""
    module = getattr(obj, "__module__", None) or ""
    if what == "class" and callable(obj) and not module.startswith("sklmotion"):
        return True
    return skip


def setup(app):
    app.connect("autodoc-skip-member", skip_foreign_members)


write_api_reference()
