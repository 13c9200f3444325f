"""MkDocs hook: the site's home page is the README (one source for both), with its links
into docs/ made relative to the site."""

from pathlib import Path

README = Path(__file__).parents[1] / "README.md"


def on_page_markdown(markdown, page, config, files):
    if page.file.src_uri != "index.md":
        return markdown
    text = README.read_text()
    return text.replace("](docs/", "](")
