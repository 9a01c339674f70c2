"""The README and docs/*.md hold together: every relative Markdown link (inline, image or
reference definition) in README.md and docs/*.md points to a file or directory that exists, every
#anchor to a heading of the target page (GitHub's slugs), every page in docs/ is linked from the
README, and the README stays a first screen (under 200 lines). Links inside code are not links."""
import re
from pathlib import Path
from urllib.parse import unquote

from conftest import REPO

INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFDEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+.*)?$")
EXTERNAL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:")


def pages():
    return [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def prose_lines(text):
    """(line number, line) outside fenced code blocks, with inline code spans blanked."""
    fence = None
    for n, line in enumerate(text.splitlines(), 1):
        m = re.match(r"^\s{0,3}(`{3,}|~{3,})", line)
        if m:
            if fence is None:
                fence = m.group(1)[0] * len(m.group(1))
            elif m.group(1).startswith(fence):
                fence = None
            continue
        if fence is None:
            yield n, re.sub(r"(`+)(.+?)\1", lambda s: " " * len(s.group(0)), line)


def slug(heading):
    """GitHub's anchor of a heading: markup dropped, lower case, punctuation removed, spaces to -."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    text = text.replace("`", "").strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path):
    seen = {}
    out = set()
    fence = None
    for line in path.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\s{0,3}(`{3,}|~{3,})", line)
        if m:
            fence = None if fence else m.group(1)
            continue
        h = re.match(r"^\s{0,3}#{1,6}\s+(.*?)\s*#*\s*$", line)
        if h and not fence:
            s = slug(h.group(1))
            k = seen.get(s, 0)
            seen[s] = k + 1
            out.add(s if k == 0 else f"{s}-{k}")
    return out


def links(path):
    for n, line in prose_lines(path.read_text(encoding="utf-8")):
        for m in INLINE.finditer(line):
            yield n, m.group(1)
        m = REFDEF.match(line)
        if m:
            yield n, m.group(1)


def broken(path, root=REPO):
    bad = []
    for n, target in links(path):
        if EXTERNAL.match(target):
            continue
        file_part, _, anchor = target.partition("#")
        dest = (path.parent / unquote(file_part)).resolve() if file_part else path
        where = f"{path.relative_to(root)}:{n}: {target}"
        if not dest.exists():
            bad.append(f"{where}: no such file {dest}")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            bad.append(f"{where}: no heading with anchor #{anchor} in {dest.relative_to(root)}")
    return bad


def test_every_relative_link_and_anchor_resolves():
    bad = [b for p in pages() for b in broken(p)]
    assert not bad, "\n".join(bad)


def test_every_docs_page_is_linked_from_the_readme():
    readme = REPO / "README.md"
    linked = {(readme.parent / unquote(t.partition("#")[0])).resolve() for _, t in links(readme) if not EXTERNAL.match(t)}
    orphans = [str(p.relative_to(REPO)) for p in sorted((REPO / "docs").glob("*.md")) if p.resolve() not in linked]
    assert not orphans, f"docs pages no README link reaches: {orphans}"


def test_readme_is_under_200_lines():
    n = len((REPO / "README.md").read_text(encoding="utf-8").splitlines())
    assert n < 200, f"README.md has {n} lines"


def test_the_checker_sees_a_broken_link_and_a_broken_anchor(tmp_path):
    # The checker itself, on a page with one good and two bad links (and one in code, ignored).
    (tmp_path / "a.md").write_text("# Top\n## A `b` c: d\n", encoding="utf-8")
    page = tmp_path / "p.md"
    page.write_text("[ok](a.md#a-b-c-d) [gone](nope.md) [bad](a.md#missing)\n```\n[x](nope2.md)\n```\n`[y](nope3.md)`\n",
                    encoding="utf-8")
    bad = broken(page, root=tmp_path)
    assert len(bad) == 2 and "nope.md" in bad[0] and "#missing" in bad[1], bad
