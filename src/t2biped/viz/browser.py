"""Headless Chromium screenshots of a replay page (file or live server).

Meshcat's own ``captureImage`` needs a browser already connected and
hangs without one; a headless browser that opens the page itself does
not. WebGL renders on the CPU through SwiftShader (``--use-angle=swiftshader
--enable-unsafe-swiftshader``), so no GPU or display is needed. Used by
the tests, and handy for thumbnails of runs.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from contextlib import suppress
from pathlib import Path

from .errors import ReplayError

#: Executable names tried, in order (Debian's package installs ``chromium``).
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def find_chromium() -> str | None:
    """Path of a Chromium-family browser, from ``$T2BIPED_CHROMIUM`` or ``PATH``; None if absent."""
    override = os.environ.get("T2BIPED_CHROMIUM")
    if override:
        return shutil.which(override)
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def chromium_command(browser: str, url: str, png: Path, profile: str, size: tuple[int, int],
                     budget_ms: int, offline: bool) -> list[str]:
    """The command line of one headless screenshot."""
    cmd = [browser, "--headless", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--disable-quic", "--no-first-run", "--no-default-browser-check",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           "--disable-extensions", "--hide-scrollbars", "--mute-audio",
           f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1]}",
           f"--virtual-time-budget={budget_ms}", f"--screenshot={png}"]
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--no-sandbox")  # Chromium refuses to start as root with its sandbox
    if offline:
        # No name resolves: the page must bring everything it needs.
        cmd.append("--host-resolver-rules=MAP * ~NOTFOUND")
    return cmd + [url]


def screenshot(page: str | os.PathLike, png: str | os.PathLike, *, size: tuple[int, int] = (800, 600),
               budget_ms: int = 2000, timeout: float = 60.0, offline: bool | None = None,
               browser: str | None = None) -> Path:
    """Open ``page`` (a file path or an http URL) headless and save a PNG of it.

    ``budget_ms`` is Chromium's virtual time budget: how long the page runs
    (scripts, animation) before the shot. ``offline`` (default: True for
    files) makes every host name unresolvable. Every process Chromium
    started is ended before returning. Raises :class:`ReplayError` when no
    browser is found, it fails, or it takes longer than ``timeout`` s.
    """
    exe = browser or find_chromium()
    if exe is None:
        raise ReplayError("no Chromium found (install Debian's `chromium`, or set T2BIPED_CHROMIUM)")
    text = os.fspath(page)
    is_url = text.startswith(("http://", "https://", "file://"))
    url = text if is_url else Path(text).resolve().as_uri()
    out = Path(os.fspath(png)).resolve()
    out.unlink(missing_ok=True)
    with tempfile.TemporaryDirectory(prefix="t2biped-chromium-") as profile:
        cmd = chromium_command(exe, url, out, profile, size, budget_ms,
                               offline if offline is not None else not url.startswith("http"))
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                start_new_session=True)
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            proc.communicate()
            raise ReplayError(f"Chromium took longer than {timeout:g} s to screenshot {url}") from None
        finally:
            _kill_group(proc.pid)  # its helper processes (GPU, renderer, zygote), if any remain
    if proc.returncode != 0 or not out.is_file():
        tail = err.decode("utf-8", "replace").strip().splitlines()[-3:]
        raise ReplayError(f"Chromium failed (status {proc.returncode}) to screenshot {url}: "
                          + " | ".join(tail))
    return out


def _kill_group(pgid: int) -> None:
    with suppress(ProcessLookupError, PermissionError):
        os.killpg(pgid, signal.SIGKILL)
