"""A static HTML report to browse: ``make site`` (``python -m replication.tools.site``).

One page per executed notebook (nbconvert's HTML exporter, its outputs' images embedded), the
README as a page, the API reference (pdoc, from the docstrings: `API`), and an index with every
study's sentences and table, links to every page and the figures, in an ignored folder
(``site/``). It works offline: every asset is in the folder, and any script or
stylesheet the templates would fetch from the network is left out (the pages need none: they
hold no widgets and no maths to typeset).
"""

from __future__ import annotations

import argparse
import html
import re
import shutil
import sys
from pathlib import Path

from replication.experiment.paths import FIGURES, REPO

__all__ = ["SITE", "API", "build", "api_reference", "offline", "render_markdown", "main"]

SITE = REPO / "site"
"""Where `make site` writes the report (ignored by git)."""

API = ("replication.coverage", "replication.starts", "replication.envs.catalog",
       "replication.envs.wrappers", "replication.envs.sb3", "replication.experiment.engine",
       "replication.experiment.results", "replication.experiment.registries",
       "replication.studies")
"""The modules of the API reference: what a user's own code calls (APC, start selection, any
gymnasium env's starts, the SB3 callback, sweeps and their results, the registries, studies);
every public name of each has an example (`tests/test_api.py` runs them)."""

_REMOTE = re.compile(
    r"<script[^>]*\ssrc=[\"']https?://[^>]*>\s*</script>|<link[^>]*\shref=[\"']https?://[^>]*>",
    re.IGNORECASE)

STYLE = ("body{font-family:system-ui,sans-serif;max-width:70em;margin:2em auto;padding:0 1em;"
         "line-height:1.45}table{border-collapse:collapse;font-size:.85em}td,th{border:1px solid "
         "#ccc;padding:.25em .5em}img{max-width:100%}code{background:#f4f4f4}")


def offline(page: str) -> str:
    """`page` without the scripts and stylesheets it would fetch from another host."""
    return _REMOTE.sub("", page)


def render_markdown(text: str) -> str:
    """Markdown (with tables) as HTML, by mistune (nbconvert's own markdown renderer)."""
    import mistune

    return mistune.create_markdown(plugins=["table"], escape=False)(text)


def _page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>"
            f"{html.escape(title)}</title><style>{STYLE}</style></head><body>\n{body}\n"
            "</body></html>\n")


def _notebook_page(notebook: Path, out: Path) -> Path:
    import nbformat
    from nbconvert import HTMLExporter

    body, _ = HTMLExporter(template_name="lab").from_notebook_node(
        nbformat.read(notebook, as_version=4))
    target = out / f"{notebook.stem}.html"
    target.write_text(offline(body))
    return target


SAVED = re.compile(r"save_figure\(fig, f?\"([^\"]+)\"")


def _paragraph(markdown: str) -> str:
    """A markdown cell as a caption: its heading, then its first sentence, plain text."""
    lines = [line.strip() for line in markdown.splitlines()]
    heading = next((line.lstrip("#").strip() for line in lines if line.startswith("#")), "")
    body = " ".join(line for line in lines if line and not line.startswith(("#", "<!--", "|")))
    sentence = re.split(r"(?<=\.)\s", body, maxsplit=1)[0] if body else ""
    text = ". ".join(part for part in (heading, sentence) if part)
    return re.sub(r"[*`]", "", text)


def figure_captions(notebooks: Path = REPO / "notebooks") -> dict[str, str]:
    """figure name (or a pattern of names, ``{...}`` for a loop's variable) -> its caption: the
    markdown cell above the code cell that saves it, in the notebook that draws it; a study's
    notebook's figures are named by their place in its folder (``studies/<name>/<figure>``)."""
    import nbformat

    from replication.studies import study_of_notebook

    captions: dict[str, str] = {}
    for path in sorted(notebooks.glob("[0-9]*.ipynb")):
        study, above = study_of_notebook(path.stem), ""
        prefix = f"studies/{study.name}/" if study is not None else ""
        for cell in nbformat.read(path, as_version=4).cells:
            if cell.cell_type == "markdown":
                above = cell.source
            for name in SAVED.findall(cell.source) if cell.cell_type == "code" else ():
                captions[prefix + name] = f"{_paragraph(above)} ({path.stem})"
    return captions


def caption_of(stem: str, captions: dict[str, str]) -> str | None:
    """The caption of figure `stem`: its own entry, or that of the pattern it matches."""
    if stem in captions:
        return captions[stem]
    for name, caption in captions.items():
        if "{" in name and re.fullmatch(re.sub(r"\\\{[^}]*\\\}", ".+", re.escape(name)), stem):
            return caption
    return None


def _pngs(figures: Path) -> list[Path]:
    """The committed figures: the top folder's and every study folder's."""
    return sorted(figures.glob("*.png")) + sorted(figures.glob("studies/*/*.png"))


def _studies(figures: Path) -> list[str]:
    """Each registered study with committed results: its title, sentences, table and figure."""
    from replication.studies import studies, study_spec
    from replication.studies.evidence import folder

    parts = []
    for name in studies():
        study, where = study_spec(name), folder(figures, study_spec(name))
        if not (where / "table.md").exists():
            continue
        parts.append(f"<h2>{html.escape(study.title)}: {html.escape(study.question)}</h2>")
        for text in ("plain.md", "summary.md", "table.md"):
            if (where / text).exists():
                parts.append(render_markdown((where / text).read_text()))
        if (where / "verdict.png").exists():
            src = (where / "verdict.png").relative_to(figures).as_posix()
            parts.append(f'<p><img src="figures/{src}" alt="{html.escape(name)}: every row"></p>')
    return parts


def _index(pages: list[Path], figures: Path, out: Path) -> str:
    parts = ["<h1>coverage-drl: does <em>Assessing and Accelerating Coverage in Deep RL</em> "
             "replicate?</h1>", *_studies(figures)]
    parts.append("<h2>Notebooks, executed at paper scale</h2><ul>")
    parts += [f'<li><a href="{p.name}">{html.escape(p.stem)}</a></li>' for p in pages]
    parts.append('<li><a href="README.html">README</a></li>'
                 '<li><a href="api/index.html">API reference</a> (every public name of the '
                 'modules a user calls, each with an example)</li></ul><h2>Figures</h2>')
    captions = figure_captions()
    for png in _pngs(figures):
        name = png.relative_to(figures).with_suffix("").as_posix()
        caption = caption_of(name, captions) or name
        parts.append(f'<figure><img src="figures/{name}.png" alt="{html.escape(caption)}">'
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    return _page("coverage-drl report", "\n".join(parts))


def api_reference(out: Path) -> Path:
    """The API reference of `API` as static HTML in `out` (pdoc, from the docstrings, offline:
    no search index script fetches anything, no source links point elsewhere); its index."""
    import pdoc
    import pdoc.render

    pdoc.render.configure(docformat="markdown", footer_text="coverage-drl", search=False,
                          show_source=False)
    pdoc.pdoc(*API, output_directory=out)
    for page in out.rglob("*.html"):
        page.write_text(offline(page.read_text()))
    return out / "index.html"


def build(notebooks: list[Path], figures: Path = FIGURES, readme: Path = REPO / "README.md",
          out: Path = SITE) -> Path:
    """Write the report for the executed `notebooks` and the `figures` folder into `out`
    (replaced); returns the index page."""
    if not notebooks:
        raise ValueError("no executed notebooks to build a site from: run `make reproduce` first")
    if out.exists():
        shutil.rmtree(out)
    (out / "figures").mkdir(parents=True)
    for png in _pngs(figures):
        target = out / "figures" / png.relative_to(figures)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(png, target)
    for name in re.findall(r"\]\(figures/([^)\s]+\.png)\)", readme.read_text()):
        if not (out / "figures" / name).exists() and (readme.parent / "figures" / name).exists():
            (out / "figures" / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(readme.parent / "figures" / name, out / "figures" / name)
    pages = [_notebook_page(nb, out) for nb in notebooks]
    (out / "README.html").write_text(_page("README", render_markdown(readme.read_text())))
    api_reference(out / "api")
    index = out / "index.html"
    index.write_text(_index(pages, figures, out))
    return index


def main(argv: list[str] | None = None) -> int:
    from replication.tools.executed import published

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SITE, help="folder to write (replaced)")
    args = parser.parse_args(argv)
    try:
        index = build(published(), out=args.out)
    except ValueError as err:
        print(f"[site] {err}", file=sys.stderr)
        return 1
    print(f"[site] {index}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
