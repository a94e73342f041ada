"""Sphinx configuration of the honu-gym documentation (built with warnings as errors)."""

project = "honu-gym"
author = "the honu-gym team"
extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_gallery.md"]
autosummary_generate = True
autodoc_default_options = {"members": True, "inherited-members": False}
numpydoc_show_class_members = False
numpydoc_validation_checks: set = set()
myst_heading_anchors = 3
suppress_warnings = ["myst.xref_missing", "myst.header"]
html_theme = "alabaster"
nitpicky = False


def _markdown_sections(app, what, name, obj, options, lines):
    """The environments' docstrings follow gymnasium's markdown: headings and tables."""
    out, table = [], False
    for line in lines:
        if line.startswith("## "):
            out += ["", f".. rubric:: {line[3:]}", ""]
            continue
        if line.lstrip().startswith("|"):
            if not table:
                out += ["", "::", ""]
                table = True
            out.append("    " + line)
            continue
        if table:
            out.append("")
            table = False
        out.append(line)
    lines[:] = out


def _plain_signature(app, what, name, obj, options, signature, return_annotation):
    """A dataclass's generated signature as a reader writes it.

    Its ``__init__`` has no source, so autodoc prints ``=<factory>`` for a
    ``default_factory`` field and ``~typing.Any`` for postponed annotations.
    """
    if signature:
        signature = signature.replace("~typing.", "").replace("=<factory>", " = ...")
        signature = signature.replace(" = <factory>", " = ...")
    return signature, return_annotation


def setup(app):
    """Register the markdown-section conversion before numpydoc reads the docstrings."""
    app.connect("autodoc-process-docstring", _markdown_sections, priority=400)
    app.connect("autodoc-process-signature", _plain_signature)
