"""Sphinx configuration of singlib's site: the course (the notebooks with their stored outputs), the docs pages and
an API reference from the docstrings.

Build it with ``bash run.sh docs`` (into ``out/site``) or ``bash .ci/docs.sh`` (CI: warnings are errors, every
internal link is checked). The source folder is the repository itself (``sphinx-build -c docs . out/site``), so
the README, ``environment.md``, the notebooks and the docs pages keep the relative links they have on GitHub.
Pages are found by glob (``SITE_PAGES``): a new notebook or docs page appears without an edit here.
"""

import html
import pkgutil
import re
import sys
from pathlib import Path

REPOSITORY = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPOSITORY))        # document this checkout's singlib, not an installed one

import singlib  # noqa: E402  (after the path is set)

project = "singlib"
author = "the singlib authors"
release = version = singlib.__version__
copyright = "singlib's authors, MIT licence"

extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.viewcode", "sphinx.ext.mathjax"]

root_doc = "docs/index"
SITE_PAGES = [
    "README.md",
    "environment.md",
    "docs/*.md",
    "docs/api/*.md",
    "notebooks/*.ipynb",
    "experiments/README.md",
    "results/*/*.md",
]
"""What the site renders, as globs relative to the repository (nothing else in the repository is a page)."""
include_patterns = SITE_PAGES
exclude_patterns = [".*", "**/.*", "out", "build", "dist", "runs", "node_modules", "**/__pycache__",
                    "**/.ipynb_checkpoints"]

# --- notebooks: rendered with their stored outputs, never executed ----------------------------------------
nb_execution_mode = "off"
nb_merge_streams = True
# The animations are text/html outputs with their own <script>: render them as they are.
nb_render_markdown_format = "myst"

# --- Markdown --------------------------------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3                   # `page.md#a-heading` links resolve (and are checked)
suppress_warnings = [
    # The course notebooks start each section at the level that reads best in JupyterLab; a jump from # to ###
    # is not an error for a reader.
    "myst.header",
]

# --- the API reference ----------------------------------------------------------------------------------
# Every cross-reference to a singlib object must resolve (a renamed function in a type hint fails the build);
# references to other libraries (numpy.ndarray, torch.Tensor, ...) are left unlinked, as the build is offline.
nitpicky = True
nitpick_ignore_regex = [(r"py:.*", r"(?!singlib(\.|$)).*")]
# ignore-module-all: a module's page documents what the module defines, not what it re-exports (singlib's
# ``__init__`` re-exports SingulationConfig, which would otherwise be documented twice).
autodoc_default_options = {"members": True, "show-inheritance": True, "ignore-module-all": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_preserve_defaults = True


def _parses_cleanly(text: str, env) -> bool:
    """Whether ``text`` is reStructuredText that docutils reads without a warning (``env``: Sphinx's, which its
    roles need while a build runs)."""
    from docutils.core import publish_doctree
    from docutils.nodes import problematic, system_message
    # report_level 2: warnings and errors stay in the tree as system_message nodes (printed nowhere); an error
    # found by a transform (an undefined |substitution|) leaves a problematic node.
    doctree = publish_doctree(text, settings_overrides={"report_level": 2, "halt_level": 5, "warning_stream": False,
                                                        "env": env})
    return not any(True for _ in doctree.findall(lambda node: isinstance(node, (system_message, problematic))))


def docstring_as_written(app, what, name, obj, options, lines: list[str]) -> None:
    """Show a docstring as its author laid it out (autodoc's ``autodoc-process-docstring`` hook).

    singlib's docstrings are plain text in the layout ``help()`` shows: one argument a line, aligned
    continuations, ``|a - b|`` for norms. Read as reStructuredText, those lines would run together into one
    paragraph or fail to parse. So the summary (up to the first blank line) is read as reStructuredText where it
    parses cleanly (``literals`` render as code), and the rest, or a summary that does not parse, is shown as
    written (``docstring_body_html``: its line breaks and indents kept, long lines wrapped, ``literals`` as code).
    """
    if not lines:
        return
    blank = lines.index("") if "" in lines else len(lines)
    summary, body = lines[:blank], lines[blank:]
    while body and not body[0].strip():
        body.pop(0)
    while body and not body[-1].strip():
        body.pop()
    new = list(summary) if _parses_cleanly("\n".join(summary), app.env) else docstring_body_html(summary)
    if body:
        new += ["", *docstring_body_html(body)]
    lines[:] = [*new, ""]


def docstring_body_html(body: list[str]) -> list[str]:
    """A docstring's body as a raw HTML block of reStructuredText: the text as written (escaped), wrapped at the
    page's width with its line breaks and indents kept (``white-space: pre-wrap``), ````literals```` as code."""
    text = html.escape("\n".join(body))
    text = re.sub(r"``(.+?)``", r"<code>\1</code>", text, flags=re.S)
    return [".. raw:: html", "", '   <div class="docstring-body" style="white-space: pre-wrap">',
            *(("   " + line) if line.strip() else "" for line in text.splitlines()), "   </div>"]


def skip_foreign(app, what, name, obj, skip, options):
    """Leave out what a module imported from another library (``scipy.stats.ttest_ind`` in ``singlib.reproduce``)."""
    module = getattr(obj, "__module__", None)
    if isinstance(module, str) and not module.startswith("singlib") and callable(obj):
        return True
    return None


def setup(app):
    app.connect("autodoc-process-docstring", docstring_as_written)
    app.connect("autodoc-skip-member", skip_foreign)


def _module_names() -> list[str]:
    """Every module of the singlib package, sub-packages included, in a stable order."""
    names = ["singlib"]
    for info in pkgutil.walk_packages(singlib.__path__, prefix="singlib."):
        if not info.name.split(".")[-1].startswith("_"):
            names.append(info.name)
    return sorted(names)


def _layer_of(module: str) -> str:
    top = module.split(".")[1] if "." in module else ""
    for layer, modules in singlib.LAYERS:
        if top in modules:
            return layer
    return "package" if module == "singlib" else "other"


def write_api_pages(folder: Path = REPOSITORY / "docs" / "api") -> list[Path]:
    """Write one page per module (``automodule`` with its members) and an index grouped by ``singlib.LAYERS``.

    The pages are generated, never edited by hand (the folder is git-ignored): a new module gets a page at the next
    build, a removed one loses it. A page is rewritten only when its text changes, so Sphinx's incremental build
    stays incremental.
    """
    folder.mkdir(parents=True, exist_ok=True)
    modules = _module_names()
    pages = {}
    for module in modules:
        pages[f"{module}.md"] = (f"# `{module}`\n\n```{{eval-rst}}\n.. automodule:: {module}\n```\n")
    layer_order = ["package"] + [layer for layer, _ in singlib.LAYERS] + ["other"]
    lines = ["# API reference", "",
             "Every module of singlib, from its docstrings, grouped by layer (bottom first: a module imports only",
             "from its own layer or those below it, see [the design](../design.md)).", ""]
    for layer in layer_order:
        members = [m for m in modules if _layer_of(m) == layer]
        if not members:
            continue
        lines += [f"## {layer}", "", "```{toctree}", ":maxdepth: 1", "", *members, "```", ""]
    pages["index.md"] = "\n".join(lines)
    written = []
    for name, text in pages.items():
        path = folder / name
        if not path.exists() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
        written.append(path)
    for stale in set(folder.glob("*.md")) - set(written):
        stale.unlink()
    return written


write_api_pages()

# --- the look -------------------------------------------------------------------------------------------
html_theme = "sphinx_book_theme"
html_title = "singlib: singulation by pushing"
html_extra_path = ["site_root"]            # index.html at the site's root, sending the reader to docs/index.html
html_static_path = []
html_last_updated_fmt = None
html_copy_source = True                    # the download button offers each page's source (a notebook: its .ipynb)
html_show_sourcelink = False


def _colab_repository() -> tuple[str, str] | None:
    """``(owner/name, branch)`` from the README's Colab links, or None while they hold the placeholder OWNER/REPO.

    The README's links are the one place the repository's GitHub path is written; the site's Colab buttons
    follow them.
    """
    readme = (REPOSITORY / "README.md").read_text(encoding="utf-8")
    found = set(re.findall(r"colab\.research\.google\.com/github/([\w.-]+/[\w.-]+)/blob/([\w.-]+)/", readme))
    if len(found) != 1:
        return None
    (repository, branch), = found
    return None if repository == "OWNER/REPO" else (repository, branch)


html_theme_options = {"use_download_button": True, "show_toc_level": 2}
_colab = _colab_repository()
if _colab:
    html_theme_options.update({
        "repository_url": f"https://github.com/{_colab[0]}", "repository_branch": _colab[1], "path_to_docs": "",
        "use_repository_button": True, "launch_buttons": {"colab_url": "https://colab.research.google.com"}})
