"""mkdocs hooks: the lab notebook (experiments/results/) and CONTRIBUTING / CHANGELOG in the site.

The guide (docs/) and the notebook (experiments/results/**/README.md) link each other with real
relative paths, so that every link also works on GitHub. Two hooks make mkdocs check them:

- on_files adds CONTRIBUTING.md, CHANGELOG.md, every notebook README and every file under
  experiments/results/ that a page links to (a picture, a table, another .md) to the site, at
  its path from the repository root (experiments/results/...);
- on_page_markdown resolves each relative link against the page's real file and rewrites it to
  the linked file's place in the site. mkdocs then validates it as any other link: a link to a
  file that does not exist is a warning (an error with --strict). A link that leaves the two
  trees, or names a folder instead of a file, is a warning here.

Two small helpers of the API reference: on_page_markdown also expands docs/api/modules.md's
marker into one mkdocstrings block per module of dcdac_jax that has no page of its own (read
from the package on disk), and on_page_content drops the Sphinx role names (``:func:``) that
the docstrings write before a name.
"""

from __future__ import annotations

import logging
import os
import pkgutil
import posixpath
import re
from pathlib import Path

from mkdocs.structure.files import File

log = logging.getLogger("mkdocs.hooks.notebook")

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "experiments" / "results"
ROOT_PAGES = ("CONTRIBUTING.md", "CHANGELOG.md")
LINK = re.compile(r"(\]\()([^)\s]+)(\))")  # [text](target) and ![alt](target)
EXTERNAL = re.compile(r"^([a-z][a-z0-9+.-]*:|/|#)")  # http:, mailto:, /absolute, #anchor


def site_uri(path: Path, docs_dir: Path) -> str | None:
    """The path a real file has in the site (docs/x -> x, the rest from the root), or None."""
    if path.is_relative_to(docs_dir):
        return path.relative_to(docs_dir).as_posix()
    if path.is_relative_to(NOTEBOOK) or path.parent == ROOT and path.name in ROOT_PAGES:
        return path.relative_to(ROOT).as_posix()
    return None


def link_targets(page: Path):
    """The real paths of a markdown file's relative links."""
    for m in LINK.finditer(page.read_text(encoding="utf-8")):
        target = m.group(2).partition("#")[0]
        if target and not EXTERNAL.match(target):
            yield Path(os.path.normpath(page.parent / target))


def on_files(files, config):
    docs_dir = Path(config.docs_dir)
    todo = [p for p in (ROOT / name for name in ROOT_PAGES) if p.is_file()]
    todo += sorted(NOTEBOOK.glob("**/README.md"))
    todo += [Path(f.abs_src_path) for f in files.documentation_pages()]
    seen = {Path(f.abs_src_path) for f in files}
    while todo:
        path = todo.pop()
        if path not in seen:
            seen.add(path)
            uri = site_uri(path, docs_dir)
            assert uri is not None, path
            files.append(
                File(uri, src_dir=str(ROOT), dest_dir=config.site_dir, use_directory_urls=config.use_directory_urls)
            )
        if path.suffix == ".md":
            todo += [t for t in link_targets(path) if t not in seen and t.is_file() and t.is_relative_to(NOTEBOOK)]
    return files


API_MODULES = "<!-- the other modules of dcdac_jax -->"
NOT_IN_API = ("cli",)  # the console script: its reference is `dcdac <command> --help` and the guide


def api_modules(docs_dir: Path) -> str:
    """One mkdocstrings block per module or subpackage of dcdac_jax without an api/<name>.md page
    of its own, found on disk, so that a module added or split appears without editing a page."""
    names = sorted(
        m.name
        for m in pkgutil.iter_modules([str(ROOT / "dcdac_jax")])
        if m.name not in NOT_IN_API and not (docs_dir / "api" / f"{m.name}.md").exists()
    )
    return "\n\n".join(f"::: dcdac_jax.{name}" for name in names)


def on_page_markdown(markdown, page, config, files):
    docs_dir = Path(config.docs_dir)
    if API_MODULES in markdown:
        markdown = markdown.replace(API_MODULES, api_modules(docs_dir))
    here = Path(page.file.abs_src_path).parent
    page_dir = posixpath.dirname(page.file.src_uri)

    def rewrite(m):
        target, hash_, anchor = m.group(2).partition("#")
        if not target or EXTERNAL.match(target):
            return m.group(0)
        real = Path(os.path.normpath(here / target))
        uri = site_uri(real, docs_dir)
        if uri is None:
            log.warning(f"{page.file.src_uri}: link {m.group(2)!r} leaves docs/ and experiments/results/")
            return m.group(0)
        if real.is_dir():
            log.warning(f"{page.file.src_uri}: link {m.group(2)!r} names a folder; link its README.md")
            return m.group(0)
        return m.group(1) + posixpath.relpath(uri, page_dir or ".") + hash_ + anchor + m.group(3)

    return LINK.sub(rewrite, markdown)


ROLE = re.compile(r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const):(?=<code)")


def on_page_content(html, page, config, files):
    return ROLE.sub("", html)
