"""The report document model: one set of blocks, written as Markdown and as HTML (jinja2)."""

from html.parser import HTMLParser

import numpy as np
import pytest

from demosift.experiments.document import Bullets, Document, Figure, Section, Table


class _Structure(HTMLParser):
    """Records each element's ancestors, and whether the page is well nested."""

    def __init__(self):
        super().__init__()
        self.stack, self.seen, self.ok = [], [], True

    def handle_starttag(self, tag, attrs):
        self.seen.append((tag, tuple(self.stack), dict(attrs)))
        if tag not in ("meta", "img"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.ok = False
        else:
            self.stack.pop()


@pytest.fixture
def document(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot(np.arange(3))
    fig.savefig(tmp_path / "f.png")
    plt.close(fig)
    return Document(
        "A *title*",
        [
            Section(
                "Numbers",
                ["**Bold** and `code` <script>x</script>", Table(["a", "b"], [["1", "2"]])],
            ),
            Section("Findings", [Bullets(["first", "second"]), Figure("f.png", "the curve")]),
        ],
        intro=["Before the sections."],
    )


def test_markdown_and_html_come_from_the_same_blocks(document, tmp_path):
    md_path, html_path = document.write(tmp_path)
    md, page = md_path.read_text(), html_path.read_text()
    assert "| a | b |" in md and "- first" in md and "![the curve](f.png)" in md
    parser = _Structure()
    parser.feed(page)
    assert parser.ok and not parser.stack  # every element closed, in order
    lis = [parents for tag, parents, _ in parser.seen if tag == "li"]
    assert len(lis) == 2 and all(p[-1] == "ul" for p in lis)  # no <li> without its <ul>
    assert "<b>Bold</b>" in page and "<code>code</code>" in page and "<i>title</i>" in page
    assert "<script>" not in page and "&lt;script&gt;" in page  # text is escaped
    imgs = [attrs for tag, _, attrs in parser.seen if tag == "img"]
    assert imgs and imgs[0]["src"].startswith("data:image/png;base64,")
    assert "<table>" in page and page.count("<td>") == 2
