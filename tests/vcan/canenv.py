"""Real SocketCAN for tests: native vcan when this machine has it, else a UML guest.

A test hands a bash script to ``env.run(script)``; the script runs where vcan
exists (on this machine as root, or inside a User-Mode Linux guest whose root
is a throwaway overlay of this machine's root), writes what it observed into
its job folder (``$JOB``), and the host-side test asserts on those files.

Environment of every script:

    CAN      the vcan interface to use (created and up before the script)
    JOB      the job's own folder, shared with the host (write results here)
    REPO     the project checkout
    VBIN     bin/ of the venv running the tests (tiltcan, python, cantools)
    GUEST    "uml" or "native"

One guest serves many scripts (one boot per test module, say); every wait has
a deadline, and the guest's whole process group is killed if it hangs.

Guest layout (see docs/testing.md):
  * this machine's / is the guest's root through hostfs, mounted read-only;
  * the scripts run in a chroot on an overlay (lower: that root, upper: a
    tmpfs), so anything they write vanishes with the guest;
  * one exchange folder under the repo's ``.uml/`` (never under /tmp: a
    systemd guest's tmpfiles would empty it) is mounted read-write at the
    same path, so paths mean the same thing inside and out;
  * kind "systemd" execs real systemd in that chroot instead of a bare agent;
    the agent then runs as a service and the scripts can use systemctl.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

from .guest_boot import AGENT, INIT  # what the guest runs: its agent and its PID 1

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
STATE = REPO / ".uml"  # git-ignored
UML_BINARY = "linux.uml"
UML_MODULES = Path("/usr/lib/uml/modules")
GUEST_PYTHON = "/usr/bin/python3"  # Debian's: readable by every user, unlike pyenv under /root
SHIM_SOURCE = HERE / "xstate_shim.c"
NEEDED_TOOLS = ("candump", "cansend", "canplayer", "cangen", "modprobe", "ip", "cc")

_counter = 0


class CanEnvUnavailable(RuntimeError):
    """Neither native vcan nor the UML guest can run here; the message says why."""


class GuestError(RuntimeError):
    """The guest died, hung or did not boot; the message carries its console tail."""


@dataclass
class JobResult:
    rc: int
    stdout: str
    stderr: str
    dir: Path
    elapsed: float
    timed_out: bool

    def file(self, name: str) -> Path:
        return self.dir / name

    def text(self, name: str) -> str:
        return (self.dir / name).read_text()

    def json(self, name: str):
        return json.loads((self.dir / name).read_text())

    def describe(self) -> str:
        return (
            f"job {self.dir.name}: rc={self.rc} timed_out={self.timed_out} "
            f"elapsed={self.elapsed:.1f}s\n--- stdout (tail)\n{self.stdout[-3000:]}"
            f"\n--- stderr (tail)\n{self.stderr[-3000:]}"
        )

    def check(self) -> "JobResult":
        if self.rc != 0 or self.timed_out:
            raise AssertionError("scenario script failed\n" + self.describe())
        return self


# --------------------------------------------------------------------------- detection


def native_vcan_reason() -> str | None:
    """None when this machine can create vcan links itself, else why not."""
    if os.geteuid() != 0:
        return "not root (native vcan needs root to create links)"
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError) as exc:
        # the kernel may still have vcan as a module that is not loaded yet
        subprocess.run(["modprobe", "-q", "vcan"], check=False, capture_output=True)
        subprocess.run(["modprobe", "-q", "can-raw"], check=False, capture_output=True)
        try:
            socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
        except OSError:
            return f"this kernel has no CAN sockets ({exc})"
    probe = "tcprobe0"
    r = subprocess.run(["ip", "link", "add", "dev", probe, "type", "vcan"], capture_output=True, text=True)
    if r.returncode != 0:
        return f"cannot create a vcan link: {r.stderr.strip()}"
    subprocess.run(["ip", "link", "del", "dev", probe], capture_output=True)
    return None


def uml_reason() -> str | None:
    """None when the UML guest can run here, else what is missing."""
    missing = [t for t in (UML_BINARY, *NEEDED_TOOLS) if shutil.which(t) is None]
    if missing:
        return (f"missing {', '.join(missing)} (apt-get install user-mode-linux kmod can-utils "
                f"iproute2 gcc)")
    if not _module_version():
        return f"no UML kernel modules under {UML_MODULES}"
    if not Path(GUEST_PYTHON).exists():
        return f"{GUEST_PYTHON} missing (Debian's python3)"
    return None


def _module_version() -> str | None:
    if not UML_MODULES.is_dir():
        return None
    versions = sorted(p.name for p in UML_MODULES.iterdir() if (p / "modules.dep").exists())
    return versions[-1] if versions else None


def choose(kind: str = "vcan") -> "CanEnv":
    """The best CAN environment of this machine, or CanEnvUnavailable.

    kind "vcan": native vcan if possible, else the UML guest.
    kind "systemd": always the UML guest (real systemd as PID 1 of its own).
    ``TILTCAN_CANENV=uml`` forces the guest (to test the guest on a machine
    with native vcan).
    """
    reasons = []
    if kind == "vcan" and os.environ.get("TILTCAN_CANENV", "") != "uml":
        why = native_vcan_reason()
        if why is None:
            return NativeEnv()
        reasons.append(f"native vcan: {why}")
    why = uml_reason()
    if why is None:
        return UmlGuest(kind)
    reasons.append(f"UML guest: {why}")
    raise CanEnvUnavailable("; ".join(reasons))


# --------------------------------------------------------------------------- common


class CanEnv:
    kind = "vcan"
    name = "?"
    channel = "vcan0"

    def __init__(self) -> None:
        global _counter
        _counter += 1
        STATE.mkdir(exist_ok=True)
        self.dir = STATE / f"run-{os.getpid()}-{_counter}-{int(time.time())}"
        self.jobs = self.dir / "jobs"
        self.jobs.mkdir(parents=True)
        self._n = 0

    def __enter__(self) -> "CanEnv":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _new_job(self, script: str, name: str) -> tuple[int, Path]:
        self._n += 1
        job = self.jobs / f"{self._n:03d}-{name}"
        job.mkdir()
        (job / "script.sh").write_text(
            "set -euo pipefail\n" + textwrap.dedent(script).lstrip("\n")
        )
        return self._n, job

    def script_env(self, job: Path) -> dict[str, str]:
        env = {
            "CAN": self.channel,
            "JOB": str(job),
            "REPO": str(REPO),
            "VBIN": str(Path(sys.executable).parent),
            "GUEST": self.name,
            "OPENBLAS_NUM_THREADS": "1",
            "PYTHONUNBUFFERED": "1",
        }
        # a folder put on the scripts' PYTHONPATH, e.g. with a sitecustomize.py that breaks a
        # behaviour on purpose, to see the test that names it fail (docs/testing.md)
        if os.environ.get("TILTCAN_GUEST_PYTHONPATH"):
            env["PYTHONPATH"] = os.environ["TILTCAN_GUEST_PYTHONPATH"]
        return env

    def start(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def run(self, script: str, timeout: float = 120.0, name: str = "job") -> JobResult:  # pragma: no cover
        raise NotImplementedError

    def close(self) -> None:
        if os.environ.get("TILTCAN_KEEP_UML") != "1":
            shutil.rmtree(self.dir, ignore_errors=True)


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except FileNotFoundError:
        return ""


# --------------------------------------------------------------------------- native


class NativeEnv(CanEnv):
    """vcan on this machine's own kernel; a link of our own so a user's vcan0 is untouched."""

    name = "native"
    channel = "tcvcan0"

    def start(self) -> None:
        subprocess.run(["ip", "link", "del", "dev", self.channel], capture_output=True)
        subprocess.run(["ip", "link", "add", "dev", self.channel, "type", "vcan"], check=True)
        subprocess.run(["ip", "link", "set", "up", self.channel], check=True)

    def run(self, script: str, timeout: float = 120.0, name: str = "job") -> JobResult:
        _, job = self._new_job(script, name)
        env = dict(os.environ, **self.script_env(job))
        t0 = time.monotonic()
        with open(job / "stdout", "w") as out, open(job / "stderr", "w") as err:
            proc = subprocess.Popen(["bash", str(job / "script.sh")], cwd=job, env=env,
                                    stdout=out, stderr=err, start_new_session=True)
            timed_out = False
            try:
                rc = proc.wait(timeout)
            except subprocess.TimeoutExpired:
                timed_out = True
                os.killpg(proc.pid, signal.SIGKILL)
                rc = proc.wait()
        # the link must exist for the next script even if this one deleted it
        if subprocess.run(["ip", "link", "show", self.channel], capture_output=True).returncode:
            self.start()
        return JobResult(rc, _read(job / "stdout"), _read(job / "stderr"), job,
                         time.monotonic() - t0, timed_out)

    def close(self) -> None:
        subprocess.run(["ip", "link", "del", "dev", self.channel], capture_output=True)
        super().close()


# --------------------------------------------------------------------------- UML guest



def _shim() -> Path:
    """Build (once) the LD_PRELOAD shim that lets linux.uml run on AVX-512/AMX hosts."""
    so = STATE / "xstate_shim.so"
    if not so.exists() or so.stat().st_mtime < SHIM_SOURCE.stat().st_mtime:
        tmp = STATE / f"xstate_shim.{os.getpid()}.so"
        r = subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", str(tmp), str(SHIM_SOURCE), "-ldl"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise GuestError(f"cannot build {SHIM_SOURCE.name}: {r.stderr}")
        os.replace(tmp, so)
    return so


GUEST_RT_PRIORITY = 1


def _guest_priority() -> None:  # pragma: no cover - runs in the child before exec
    """The guest's one CPU ahead of the host's ordinary work: a gateway's CPU is its own,
    and the daemon in it runs SCHED_FIFO as the unit says. Every system call of a guest
    process is a ptrace hand-off between two host processes (the guest's and UML's kernel),
    and at normal priority each hand-off waits behind whatever else the host runs: with
    other work on the host the guest then loses time in slices shorter than its floor can
    see (tests/vcan/floor.py). At SCHED_FIFO 1 each hand-off runs at once; the kernel's
    real-time throttling (sched_rt_runtime_us) still leaves the host 5 % of every CPU, and
    the guest sleeps on the host whenever it is idle. Where the tests may not (not root):
    nice -10, else as it is."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(GUEST_RT_PRIORITY))
        return
    except (OSError, AttributeError):
        pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, -10)
    except OSError:
        pass


class UmlGuest(CanEnv):
    """A User-Mode Linux guest with vcan; kind "systemd" boots real systemd in it."""

    name = "uml"
    channel = "vcan0"

    def __init__(self, kind: str = "vcan", binds: dict[str, str] | None = None,
                 mem: str = "1G") -> None:
        super().__init__()
        self.kind = kind
        self.binds = dict(binds or {})
        self.mem = mem
        self.proc: subprocess.Popen | None = None
        self.console = self.dir / "console.log"

    def bind(self, host_path: Path | str, guest_path: str) -> None:
        """Bind a host folder (never under /tmp) at guest_path; call before start()."""
        host_path = str(Path(host_path).resolve())
        if host_path == "/tmp" or host_path.startswith("/tmp/"):
            raise ValueError("never bind /tmp into the guest: systemd-tmpfiles would empty it")
        self.binds[host_path] = guest_path

    def start(self, boot_timeout: float = 90.0) -> None:
        (self.dir / "agent.py").write_text(AGENT)
        binds = " ".join(f"{src}={dst}" for src, dst in self.binds.items())
        init = (INIT.replace("@XCH@", str(self.dir)).replace("@KIND@", self.kind)
                .replace("@MODULES@", str(UML_MODULES)).replace("@PY@", GUEST_PYTHON)
                .replace("@BINDS@", binds))
        (self.dir / "init.sh").write_text(init)
        (self.dir / "init.sh").chmod(0o755)
        umldir = self.dir / "umid"
        umldir.mkdir()
        cmd = [UML_BINARY, f"mem={self.mem}", "root=/dev/root", "rootfstype=hostfs", "rootflags=/",
               "ro", f"init={self.dir / 'init.sh'}", "con=null", "con0=null,fd:2", "quiet",
               f"uml_dir={umldir}", f"umid=tiltcan{os.getpid()}x{self._n}"]
        env = dict(os.environ, LD_PRELOAD=str(_shim()))
        env.pop("TMPDIR", None)
        self._console_fh = open(self.console, "wb")
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._console_fh,
                                     stderr=subprocess.STDOUT, env=env, start_new_session=True,
                                     preexec_fn=_guest_priority)
        self._wait_for(self.dir / "ready.json", boot_timeout, "boot")

    def console_tail(self, n: int = 4000) -> str:
        return _read(self.console)[-n:]

    def _wait_for(self, path: Path, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not path.exists():
            if self.proc is None or self.proc.poll() is not None:
                raise GuestError(f"guest exited during {what} (rc={self.proc and self.proc.returncode})\n"
                                 f"--- console\n{self.console_tail()}")
            if time.monotonic() > deadline:
                self.kill()
                raise GuestError(f"guest hung: no {path.name} within {timeout:.0f}s ({what}); killed\n"
                                 f"--- console\n{self.console_tail()}")
            time.sleep(0.05)

    def run(self, script: str, timeout: float = 120.0, name: str = "job") -> JobResult:
        n, job = self._new_job(script, name)
        spec = {"dir": str(job), "timeout": timeout, "env": self.script_env(job)}
        self._post(f"{n:03d}-{name}", spec)
        done = self.jobs / f"{n:03d}-{name}.done.json"
        self._wait_for(done, timeout + 60.0, f"job {job.name}")
        res = json.loads(done.read_text())
        return JobResult(res["rc"], _read(job / "stdout"), _read(job / "stderr"), job,
                         res["elapsed"], res["timed_out"])

    def _post(self, stem: str, spec: dict) -> None:
        tmp = self.jobs / f"{stem}.tmp"
        tmp.write_text(json.dumps(spec))
        os.rename(tmp, self.jobs / f"{stem}.job.json")

    def kill(self) -> None:
        if self.proc is not None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()

    def close(self, timeout: float = 60.0) -> None:
        if self.proc is not None and self.proc.poll() is None:
            poweroff = ["/bin/systemctl", "poweroff", "-ff"] if self.kind == "systemd" else None
            self._n += 1
            self._post(f"{self._n:03d}-shutdown", {"shutdown": True, "poweroff": poweroff})
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                pass
        self.kill()  # always: UML leaves helper processes in its group
        self._console_fh.close()
        super().close()
