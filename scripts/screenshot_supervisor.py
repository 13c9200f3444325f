"""Take the README's screenshot of the supervisor page: starts `reefscout serve` on a fresh
database, answers two queries in Chromium and saves docs/supervisor.png."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from test_supervisor import TOKEN, Server, _free_port


def main() -> None:
    from playwright.sync_api import sync_playwright

    out = Path(__file__).resolve().parents[1] / "docs" / "supervisor.png"
    with tempfile.TemporaryDirectory() as tmp:
        srv = Server(Path(tmp) / "s.sqlite", _free_port())
        try:
            with sync_playwright() as p:
                b = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True,
                                      args=["--no-sandbox"])
                page = b.new_page(viewport={"width": 1500, "height": 900})
                page.goto(f"{srv.url}/#token={TOKEN}")
                for key in ("y", "n"):
                    page.wait_for_selector(".answer-interesting", timeout=60_000)
                    page.keyboard.press(key)
                    page.wait_for_timeout(800)
                page.wait_for_selector(".answer-interesting", timeout=60_000)
                page.wait_for_timeout(2500)
                page.screenshot(path=str(out))
                b.close()
        finally:
            srv.kill()
    print(out)


if __name__ == "__main__":
    main()
