"""Looking at replay.html as a person would: headless Chromium with
software WebGL (SwiftShader), offline, takes a screenshot and logs the
network requests the page made (its NetLog). For the tests and
benchmarks/replay.py; `tbas` itself never starts a browser."""

from dataclasses import dataclass
import json
from pathlib import Path
import shutil
import subprocess
import tempfile

CHROMIUM = "chromium"
INSTALL_HINT = ("Debian's chromium package renders the replay headless: "
                "apt-get update && apt-get install -y chromium")
# Software WebGL, no display; nothing of Chromium's own that reaches out
# (the machine may be offline); a fresh profile every time.
_FLAGS = ("--headless=new", "--no-sandbox", "--use-angle=swiftshader",
          "--enable-unsafe-swiftshader", "--disable-background-networking",
          "--disable-component-update", "--disable-sync", "--no-first-run")
# A page longer than this has hung (SwiftShader renders a frame in ~50 ms).
TIMEOUT_S = 180.0
# NetLog: a request's initiator; the browser's own (its services) have
# none, a page's is its origin ("null" for a file:// page).
_BROWSER_INITIATOR = "not an origin"
_REQUEST_EVENT = "URL_REQUEST_START_JOB"


class ChromiumMissing(RuntimeError):
    pass


def chromium() -> str:
    """The chromium executable, or ChromiumMissing saying how to get it."""
    path = shutil.which(CHROMIUM)
    if path is None:
        raise ChromiumMissing(f"no `{CHROMIUM}` on PATH. {INSTALL_HINT}")
    return path


@dataclass
class PageView:
    """What Chromium saw of a page: the screenshot's path and the URLs of
    the network requests the page itself started."""

    screenshot: Path
    page_requests: list[str]


def page_requests(net_log: dict) -> list[str]:
    """The URLs of the requests in a Chromium NetLog that a page started
    (an initiator other than the browser's own)."""
    names = {number: name for name, number
             in net_log["constants"]["logEventTypes"].items()}
    urls = []
    for event in net_log["events"]:
        params = event.get("params", {})
        if (names.get(event["type"]) == _REQUEST_EVENT and "url" in params
                and params.get("initiator") != _BROWSER_INITIATOR):
            urls.append(params["url"])
    return urls


def view_page(html: Path, screenshot: Path, *, size=(900, 600),
              virtual_time_ms: int = 8000) -> PageView:
    """Opens `html` (a local file) in headless Chromium at `size` pixels,
    lets `virtual_time_ms` of page time pass (animations play in it), and
    saves the screenshot as PNG at `screenshot`."""
    executable = chromium()
    screenshot = Path(screenshot).resolve()
    screenshot.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="tbas-chromium-") as profile:
        net_log = Path(profile) / "netlog.json"
        command = [executable, *_FLAGS, f"--user-data-dir={profile}",
                   f"--window-size={size[0]},{size[1]}",
                   f"--virtual-time-budget={virtual_time_ms}",
                   f"--log-net-log={net_log}",
                   f"--screenshot={screenshot}",
                   Path(html).resolve().as_uri()]
        done = subprocess.run(command, capture_output=True, text=True,
                              timeout=TIMEOUT_S)
        if done.returncode != 0 or not screenshot.exists():
            raise RuntimeError(f"chromium failed ({done.returncode}): "
                               f"{done.stderr.strip()[-500:]}")
        requests = page_requests(json.loads(net_log.read_text()))
    return PageView(screenshot=screenshot, page_requests=requests)
