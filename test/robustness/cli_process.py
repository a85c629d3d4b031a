"""Helpers for the robustness tests that run ``terrain-mapping`` as a process: start, wait, signal, check.

Every run gets a ROS domain of its own, free on this machine when it starts (so parallel test runs do not
meet) and distinct per run (so a case never sees what an earlier case left behind).
Waiting is polling with a deadline.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from terrain_mapping.bag.reader import open_bag
from terrain_mapping.graph.domain_watch import FREE_DOMAIN_CANDIDATES, free_domain_id

from ..helpers import REPO, SMALL

CLI = Path(sys.executable).with_name("terrain-mapping")

#: Scans answered (the progress bar on stderr: a line per 10 % of 400 scans) that mean a run is under way.
SCANS_UNDER_WAY = 40

_used_domains: set[int] = set()


def own_domain() -> int:
    """A ROS domain for one CLI run: free on this machine now, and not given to another run of this session.

    From 1–101 like the runs' own choice: above it the RTPS ports fall in Linux's ephemeral range, where
    a port taken by any socket can push a participant out of the range its peers look in at first, and
    discovery then waits for the slow announcements.
    """
    candidates = [d for d in FREE_DOMAIN_CANDIDATES if d not in _used_domains
                  and d != int(os.environ.get("ROS_DOMAIN_ID", "0"))]
    domain = free_domain_id(candidates)
    _used_domains.add(domain)
    return domain


def wait_for(condition: Callable[[], bool], timeout_s: float, what: str, *, step_s: float = 0.05) -> None:
    """Poll ``condition`` until it holds; fail naming ``what`` at the deadline."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(step_s)


def children_of(pid: int) -> list[int]:
    """The direct children of ``pid`` (Linux ``/proc``)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def is_gone(pid: int) -> bool:
    """Whether ``pid`` no longer runs (gone, or a zombie waiting for a parent that will not reap it)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[0] in ("Z", "X")


@dataclass
class CliRun:
    """One ``terrain-mapping`` process with its stderr in a file."""

    proc: subprocess.Popen
    out: Path
    err_path: Path
    domain: int | None
    children: list[int] = field(default_factory=list)

    @property
    def bag(self) -> Path:
        return self.out / "bag"

    def stderr(self) -> str:
        return self.err_path.read_text()

    def bag_bytes(self) -> int:
        files = list(self.bag.glob("*.mcap"))
        return files[0].stat().st_size if files else 0

    def scans_done(self) -> int:
        """Scans answered so far, as the progress bar on stderr last said."""
        return max((int(n) for n in re.findall(r"scans: (\d+)/", self.stderr())), default=0)

    def wait_for_scans(self, scans: int, timeout_s: float = 60.0) -> None:
        """Until the progress bar says ``scans`` scans are done (the run is under way, not starting)."""

        def under_way() -> bool:
            assert self.proc.poll() is None, f"the run ended early:\n{self.stderr()}"
            return self.scans_done() >= scans

        wait_for(under_way, timeout_s, f"{scans} scans done by {self.out.name}")

    def wait_for_children(self, n: int = 3, timeout_s: float = 30.0) -> list[int]:
        """Until ``n`` node processes run under this one; remembers and returns their pids."""
        wait_for(lambda: len(children_of(self.proc.pid)) >= n, timeout_s, f"{n} node processes")
        self.children = children_of(self.proc.pid)
        return self.children

    def signal(self, *signals: int) -> None:
        for sig in signals:
            self.proc.send_signal(sig)

    def finish(self, timeout_s: float = 60.0) -> int:
        """Wait for the exit code (killing the process at the deadline, which fails the caller)."""
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(
                f"terrain-mapping did not exit within {timeout_s:.0f} s:\n{self.stderr()}"
            ) from None

    def kill(self) -> None:
        for pid in [self.proc.pid, *self.children]:
            if not is_gone(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        self.proc.wait()


def start_cli(
    tmp_path: Path,
    name: str,
    *args: str,
    command: str = "run",
    domain: int | None = -1,
    scans: int | None = 400,
    out: Path | None = None,
) -> CliRun:
    """Start ``terrain-mapping COMMAND --config test_small.yaml --out tmp/NAME ARGS`` as a process.

    ``domain``: -1 (default) a fresh :func:`own_domain`, None leaves ``ROS_DOMAIN_ID`` unset (the run
    picks one), an int sets it. ``out`` replaces the output folder (stderr stays in ``tmp_path``).
    """
    out = out if out is not None else tmp_path / name
    env = dict(os.environ)
    if domain == -1:
        domain = own_domain()
    if domain is None:
        env.pop("ROS_DOMAIN_ID", None)
    else:
        env["ROS_DOMAIN_ID"] = str(domain)
    argv = [str(CLI), command, "--config", str(SMALL), "--out", str(out)]
    if scans is not None:
        argv += ["--set", f"scans={scans}"]
    err_path = tmp_path / f"{name}.stderr"
    with open(err_path, "w") as err:
        proc = subprocess.Popen(
            [*argv, *args],
            stdout=subprocess.DEVNULL,
            stderr=err,
            cwd=REPO,
            env=env,
            # The signals must reach Python's handlers even if the test runs under a shell ignoring them.
            preexec_fn=lambda: [signal.signal(s, signal.SIG_DFL) for s in (signal.SIGINT, signal.SIGHUP)],
        )
    return CliRun(proc=proc, out=out, err_path=err_path, domain=domain)


def read_whole_bag(bag: Path, *, skip_damaged: bool = False) -> dict[str, int]:
    """Open ``bag`` with the project's reader, decode every message; returns messages read per topic.

    Also checks that the counts in ``metadata.yaml`` (corrected for skipped damage) are the messages
    that are there.
    """
    reader = open_bag(bag, skip_damaged=skip_damaged)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
        read = dict.fromkeys(counts, 0)
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            read[conn.topic] += 1
    finally:
        reader.close()
    assert read == counts, f"metadata.yaml says {counts}, the bag holds {read}"
    return read
