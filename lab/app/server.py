"""`lab serve`: the viser server, one TabApp (session + GUI) per browser tab.

    lab serve [LESSON] [--host 127.0.0.1] [--port 8080] [--lessons-dir DIR] [--lite]

The lessons are loaded and validated before the server starts, so a bad LESSON or
--lessons-dir exits 2 with one line (the CLI prints the LessonError). viser moves to
the next port when one is busy; the URL printed is the one really served. The share
button (a public tunnel) is hidden. `--lite` turns off shadows and the environment map
and simplifies meshes, for laptops without a GPU and for the browser tests.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import viser

from lab.app.gui import TabApp
from lab.exceptions import LessonError
from lab.lessons import Lesson, list_lessons, load_lesson

BRAND = (31, 119, 180)
SWITCH_INTERVAL = 0.001  # [s] GIL switch interval of the server process
ANALYSIS_WORKERS = 2  # threads that schedule every tab's analysis (theory, root locus, variants)


RUN_NICENESS = 10  # the variants' processes yield the CPU to the tabs (and, on one machine, the browsers)


def _background_worker() -> None:
    try:
        os.nice(RUN_NICENESS)
    except OSError:  # not allowed here: run at normal priority
        pass


def run_workers() -> int:
    """Processes for the variants' headless runs: the cores the server's own GIL leaves free."""
    return max(1, (os.cpu_count() or 2) - 1)


class LabServer:
    """The running lab: a viser server and the tabs connected to it.

    The variants run in worker processes started with "spawn", which imports the main
    module again: a script that makes a LabServer needs the usual
    `if __name__ == "__main__":` guard (`lab serve`, pytest and the benchmark have it).
    """

    def __init__(
        self,
        lesson: str | Path | None = None,
        host: str = "127.0.0.1",
        port: int = 8080,
        lessons_dir: Path | None = None,
        lite: bool = False,
        verbose: bool = False,
    ) -> None:
        self.lessons: list[Lesson] = list_lessons(lessons_dir)  # LessonError if the folder is bad
        if lesson is not None:
            first = load_lesson(lesson, lessons_dir)
            if not any(l.id == first.id and l == first for l in self.lessons):
                self.lessons = [first, *[l for l in self.lessons if l.id != first.id]]
        elif self.lessons:
            first = self.lessons[0]
        else:
            where = lessons_dir if lessons_dir is not None else "the lab's lessons folder"
            raise LessonError(f"--lessons-dir: no lesson presets (*.toml) in {where}")
        self.first_lesson = first
        self.lite = lite
        # every tab's simulation thread, the drawing and viser's event loop share one GIL:
        # hand it over every 1 ms (default 5 ms) so a slider event waits less for it
        sys.setswitchinterval(SWITCH_INTERVAL)
        # a tab that closes while it is being drawn: viser warns for every message it drops
        warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection")
        self.jobs = ThreadPoolExecutor(ANALYSIS_WORKERS, thread_name_prefix="lab-analysis")
        # variants run in other processes: a UR5 variant is ~0.2 s of CPU, and in this
        # process it would hold the GIL that every tab's simulation thread needs
        self.runs = ProcessPoolExecutor(
            run_workers(), mp_context=multiprocessing.get_context("spawn"), initializer=_background_worker
        )
        self.tabs: dict[int, TabApp] = {}
        self._tabs_lock = threading.Lock()
        self.requested_port = port
        self.viser = viser.ViserServer(host=host, port=port, label="Torque Lab", verbose=verbose)
        self.viser.gui.configure_theme(show_share_button=False, brand_color=BRAND, show_logo=False)
        self.viser.scene.configure_default_lights(enabled=True, cast_shadow=not lite)
        if lite:  # no environment map: light the scene with two cheap lights instead
            self.viser.scene.configure_environment_map(None)
            self.viser.scene.add_light_ambient("/lights/ambient", intensity=1.2)
            self.viser.scene.add_light_directional("/lights/sun", intensity=2.0, position=(1.5, -3.0, 4.0))
        self.viser.on_client_connect(self._connect)
        self.viser.on_client_disconnect(self._disconnect)

    @property
    def host(self) -> str:
        return self.viser.get_host()

    @property
    def port(self) -> int:
        return self.viser.get_port()

    @property
    def url(self) -> str:
        host = self.host
        shown = "localhost" if host in ("0.0.0.0", "::") else host
        return f"http://{shown}:{self.port}"

    def _connect(self, client: viser.ClientHandle) -> None:
        try:
            tab = TabApp(self, client, self.first_lesson)
        except Exception:  # noqa: BLE001 - a failure here must not take the tab or the server down
            import traceback

            traceback.print_exc()
            return
        with self._tabs_lock:
            self.tabs[client.client_id] = tab
        if client.client_id not in self.viser.get_clients():  # closed while we were building
            self._disconnect(client)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._tabs_lock:
            tab = self.tabs.pop(client.client_id, None)
        if tab is not None:
            tab.close()

    def wait_for_tabs(self, n: int, timeout: float = 30.0) -> list[TabApp]:
        """Block until n tabs are connected and built (tests, benchmark)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self._tabs_lock:
                tabs = list(self.tabs.values())
            if len(tabs) >= n:
                return tabs
            time.sleep(0.02)
        raise TimeoutError(f"{n} tabs did not connect within {timeout} s (have {len(self.tabs)})")

    def stop(self) -> None:
        with self._tabs_lock:
            tabs = list(self.tabs.values())
            self.tabs.clear()
        for tab in tabs:
            tab.close()
        self.viser.stop()
        self.jobs.shutdown(wait=False, cancel_futures=True)
        self.runs.shutdown(wait=True, cancel_futures=True)  # wait=False trips Python's atexit hook


def serve(
    lesson: str | None = None,
    host: str = "127.0.0.1",
    port: int = 8080,
    lessons_dir: Path | None = None,
    lite: bool = False,
) -> int:
    """Run the browser lab until Ctrl-C. Returns the exit code (LabError propagates: exit 2)."""
    lab = LabServer(lesson, host, port, lessons_dir, lite)
    moved = f" (port {port} was busy)" if lab.port != port else ""
    print(
        f"Torque Lab: lesson '{lab.first_lesson.id}' at {lab.url}{moved}{'  [lite rendering]' if lite else ''}",
        flush=True,
    )
    if host in ("0.0.0.0", "::"):
        print("Torque Lab: listening on every network interface (classroom mode)", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("Torque Lab: stopping", file=sys.stderr)
        return 0
    finally:
        lab.stop()
