"""The documentation a newcomer navigates: docs/README.md lists every page, every relative
link of the pages and the README resolves (anchors included), and pages carry no machine's
absolute paths."""
import glob
import os
import re

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")
PAGES = sorted(glob.glob(os.path.join(DOCS, "*.md")))
LINK = re.compile(r"\]\(([^)\s]+)\)")
# pages exempt from the machine-path check (none)
MACHINE_PATHS_KNOWN = set()


def _anchors(path):
    """GitHub-style anchors of a markdown page's headings."""
    out = set()
    for line in open(path):
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            out.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return out


def test_the_index_lists_every_page():
    index = open(os.path.join(DOCS, "README.md")).read()
    linked = {os.path.normpath(os.path.join(DOCS, t.split("#")[0])) for t in LINK.findall(index)}
    missing = [os.path.basename(p) for p in PAGES if p not in linked and not p.endswith("README.md")]
    assert not missing, "docs/README.md does not list: %s" % missing
    assert os.path.join(DOCS, "architecture.md") in linked


@pytest.mark.parametrize("page", PAGES + [os.path.join(ROOT, "README.md")], ids=os.path.basename)
def test_relative_links_resolve(page):
    bad = []
    for target in LINK.findall(open(page).read()):
        if re.match(r"^[a-z]+:", target):          # http:, https:, mailto:
            continue
        path, _, anchor = target.partition("#")
        full = os.path.normpath(os.path.join(os.path.dirname(page), path)) if path else page
        if not os.path.exists(full):
            bad.append(target)
        elif anchor and full.endswith(".md") and anchor not in _anchors(full):
            bad.append(target + " (no such heading)")
    assert not bad, "%s: broken links %s" % (os.path.relpath(page, ROOT), bad)


@pytest.mark.parametrize("page", PAGES, ids=os.path.basename)
def test_no_machine_paths(page):
    if os.path.basename(page) in MACHINE_PATHS_KNOWN:
        pytest.skip("known: %s quotes build-machine paths" % os.path.basename(page))
    hits = re.findall(r"(?<![\w.])/(?:work|root|home|tmp|mnt)/[^\s`)'\"]*", open(page).read())
    assert not hits, "%s names paths of one machine: %s" % (os.path.basename(page), hits[:5])
