"""Headless Chromium (Debian's ``chromium``) as a reader: a page is shown in an iframe of a
given width (the window cannot be narrower than 500 px headless; an iframe can, and its
media queries see its own width), and the page's scroll width, client width, its images'
drawn and natural widths and the console messages are read back."""

import json
import os
import shutil
import subprocess

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

PROBE = """<!DOCTYPE html><html><body style="margin:0">
<iframe id="f" src="{src}" style="width:{width}px;height:3000px;border:0"></iframe>
<script>
document.getElementById("f").addEventListener("load", (e) => {{
  const d = e.target.contentDocument;
  const imgs = [...d.images].map((i) => [Math.round(i.getBoundingClientRect().width), i.naturalWidth]);
  document.body.setAttribute("data-probe", JSON.stringify({{scroll: d.documentElement.scrollWidth,
    client: d.documentElement.clientWidth, images: imgs, title: d.title}}));
}});
</script></body></html>"""


def view(page, width, screenshot=None):
    """``{"scroll", "client", "images": [[drawn, natural], ...], "title", "console": [...]}``
    of ``page`` (a file) shown ``width`` px wide; a PNG of it to ``screenshot``."""
    folder, name = os.path.split(os.path.abspath(page))
    probe = os.path.join(folder, f"_probe_{width}.html")
    with open(probe, "w", encoding="utf-8") as f:
        f.write(PROBE.format(src=name, width=width))
    base = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--allow-file-access-from-files",
            "--hide-scrollbars", f"--window-size={max(width, 500)},1200", "--virtual-time-budget=5000"]
    try:
        run = subprocess.run([*base, "--enable-logging=stderr", "--v=0", "--dump-dom", f"file://{probe}"],
                             capture_output=True, text=True, timeout=120)
        if screenshot:
            subprocess.run([*base, f"--screenshot={screenshot}", f"file://{probe}"], capture_output=True, timeout=120)
    finally:
        os.unlink(probe)
    start = run.stdout.find('data-probe="')
    if start < 0:
        raise AssertionError(f"the page did not load in chromium: {run.stderr[-2000:]}")
    raw = run.stdout[start + len('data-probe="'):]
    raw = raw[: raw.find('"')].replace("&quot;", '"').replace("&amp;", "&")
    out = json.loads(raw)
    out["console"] = [line for line in run.stderr.splitlines() if "CONSOLE" in line]
    return out
