"""Headless Chromium for the HTML tests: how a page lays out at a given window width.

The pages themselves hold no script; :func:`layout` opens a copy with one appended that writes
what the test asks for (the document's scroll width, the first table's headings) into the DOM,
which ``--dump-dom`` then prints."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

CHROMIUM = next(
    (shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)),
    None,
)
FLAGS = (
    *("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-sync"),
    *("--disable-background-networking", "--disable-component-update"),
)
PROBE = """<script>
const table = document.querySelector("table");
const report = {
  scrollWidth: document.documentElement.scrollWidth,
  headings: table ? [...table.querySelectorAll("th")].map((th) => th.textContent.trim()) : [],
  images: document.images.length,
};
const probe = document.createElement("pre");
probe.id = "probe";
probe.textContent = JSON.stringify(report);
document.body.append(probe);
</script>"""


def layout(page: Path, scratch: Path, width: int = 1280) -> dict:
    """Open a copy of ``page`` (in ``scratch``) in a ``width``-pixel window: the document's
    scroll width, the headings of its first table and its number of images."""
    probed = scratch / f"probed-{page.name}"
    probed.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    done = subprocess.run(
        [CHROMIUM, *FLAGS, f"--window-size={width},2000", "--virtual-time-budget=5000",
         "--dump-dom", probed.as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    found = re.search(r"<pre id=\"probe\">(.*?)</pre>", done.stdout, flags=re.S)
    assert found, f"the probe did not run: {done.stderr[-2000:]}"
    return json.loads(found.group(1).replace("&quot;", '"'))
