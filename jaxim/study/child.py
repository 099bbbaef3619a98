"""A multi-process study's work runs in a child process of the command (docs/design.md section
4.9): JAX's runtime ends a process whose coordinator is gone, or that cannot join its peers in
time, from a C++ thread (an abort, exit 134, after a screen of C++ log lines), which no Python
code in that process can catch. The parent re-runs the same command with :data:`CHILD_ENV` set,
passes the child's stdout through, filters the runtime's C++ log lines out of its stderr, hands
a SIGINT or SIGTERM on to it, and turns an abort into one line that names the process, what
happened and the fix.

The child takes the output folder's lock as a study always does; a lock left by a child that
was killed is free again at once (its ``flock`` ends with it, and its pid is dead).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time

from ..distributed import peer_in, startup_timeout
#: Set in the child's environment to the parent's pid: the process that runs the study's work.
CHILD_ENV = "JAXIM_STUDY_CHILD"
#: The line the child writes on stderr once it has joined the other processes.
JOINED = "jaxim-study-child: joined"
#: Seconds the child gets to stop after a forwarded SIGINT before it is killed (a
#: KeyboardInterrupt that lands in a garbage-collection callback is swallowed; finished chunks
#: are written atomically, so killing it loses nothing).
GRACE_S = 5.0

#: A line of the runtime's C++ logging (``E1223 22:14:05.123456  4242 file.cc:12] ...``), its
#: crash report, or a stack frame of one.
_RUNTIME_LINE = re.compile(r"^([IWEF]\d{4} \d\d:\d\d:\d\d\.\d+\s+\d+\s+\S+:\d+\]|\*\*\* |\s+@\s+"
                           r"0x|WARNING: All log messages before absl::InitializeLog|terminate "
                           r"called after|Additional GRPC error information|:UNKNOWN:)")
#: Lines after which all the rest is the dying process's crash report.
_DYING = re.compile(r"^(F\d{4} |\*\*\* |Fatal Python error)")
#: What the runtime says when the coordination service (process 0) is gone or unreachable.
_COORDINATOR_GONE = ("coordination service", "heartbeat", "UNAVAILABLE", "DEADLINE_EXCEEDED",
                     "Connection reset", "Socket closed", "failed to connect", "barrier")


def distributed(args) -> bool:
    """Whether the parsed study ``args`` ask to join other processes."""
    return bool(args.coordinator or args.num_processes or os.environ.get("JAXIM_DISTRIBUTED"))


def wanted(args) -> bool:
    """Whether this process should run the study in a child: a multi-process study, not
    already the child."""
    return distributed(args) and not os.environ.get(CHILD_ENV)


def announce_joined() -> None:
    """In the child: tell the parent the processes have joined (start-up is over)."""
    if os.environ.get(CHILD_ENV):
        print(JOINED, file=sys.stderr, flush=True)


def watch_parent() -> None:
    """In the child: end at once when the parent is gone (killed with SIGKILL, which it cannot
    hand on), so no study runs on without the command that started it."""
    try:  # the parent's pid, from the parent: it may be gone before this child gets here
        parent = int(os.environ.get(CHILD_ENV, ""))
    except ValueError:
        return
    if parent != os.getppid():
        try:
            alive = parent <= 1 or os.kill(parent, 0) is None  # pid 1 never starts a study
        except ProcessLookupError:
            alive = False
        except (PermissionError, OverflowError, ValueError):
            alive = True
        if alive:  # set by hand, or inherited: not the command that started this process
            print(f"warning: {CHILD_ENV}={os.environ[CHILD_ENV]!r} names no parent of this "
                  "process; it is jaxim's own variable, ignored here", file=sys.stderr)
            return

    def watch():  # not SIGTERM: JAX's runtime catches it in a multi-process run
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True, name="jaxim-parent-watch").start()


def who(args) -> str:
    """``process I of N`` as far as the arguments say."""
    if args.process_id is not None and args.num_processes:
        return f"process {args.process_id} of {args.num_processes}"
    return "this process"


def runtime_reason(log: list[str]) -> str:
    """The runtime's own words for why it ended the process: the message of its first fatal
    (F) or else last error (E) log line, shortened; empty when it logged none."""
    def message(line):
        text = line.split("] ", 1)[-1].strip()
        if "absl::Status: " in text:  # the status says what failed; the rest is advice
            text = text.split("absl::Status: ", 1)[1]
        return text.split(". ", 1)[0].rstrip(".")

    fatal = [message(ln) for ln in log if ln[:1] == "F" and _RUNTIME_LINE.match(ln)]
    errors = [message(ln) for ln in log if ln[:1] == "E" and _RUNTIME_LINE.match(ln)]
    text = (fatal or errors[-1:] or [""])[0]
    return text if len(text) <= 160 else text[:157] + "..."


def explain(args, rc: int, joined: bool, log: list[str], timeout_s: float) -> str:
    """The one line for a child that ended with ``rc`` (negative: by that signal) without a
    line of its own: which process, what happened, and the fix."""
    me = who(args)
    address = args.coordinator or "the address the scheduler gave"
    reason = runtime_reason(log)
    said = f" (the runtime said: {reason})" if reason else ""
    signum = -rc if rc < 0 else (signal.SIGABRT if rc == 134 else None)
    if signum not in (signal.SIGABRT, None):
        name = signal.Signals(signum).name
        return (f"{me}: was ended by {name} from outside this study; start every process "
                "again with --resume (the finished chunks are kept)")
    if not joined:
        return (f"{me}: could not join the other processes through the coordinator at "
                f"{address} within the start-up timeout of {timeout_s:g} s{said}; start every "
                "process with the same --coordinator and --num-processes and its own "
                "--process-id (JAXIM_DISTRIBUTED_TIMEOUT sets the timeout), process 0 within "
                "that time of the others")
    gone = any(m.lower() in reason.lower() for m in _COORDINATOR_GONE) or not reason
    if args.process_id != 0 and gone:
        return (f"{me}: lost the coordinator at {address} (process 0) in the middle of the "
                f"run{said}; see process 0's own output for why, then start every process "
                "again with --resume (the finished chunks are kept)")
    peer = peer_in(" ".join(log))
    if peer is not None:
        return (f"{me}: another process of this study stopped in the middle of the run"
                f"{said}; it was {peer}: see that process's own output for why, then start "
                "every process again with --resume (the finished chunks are kept)")
    return (f"{me}: the runtime ended this process in the middle of the run{said}; another "
            "process of this study may have stopped: see each one's output, then start every "
            "process again with --resume (the finished chunks are kept)")


class _Relay:
    """Reads the child's stderr: passes its lines through, except the runtime's C++ lines
    (kept in :attr:`log`) unless ``JAXIM_TRACEBACK`` asks for everything; notes the joined
    marker."""

    def __init__(self, stream, show_all: bool, prog: str):
        self.stream, self.show_all, self.prog = stream, show_all, prog
        self.log: list[str] = []
        self.said = False  # the child printed its own closing line (an error, "stopped")
        self.joined = threading.Event()
        self.dump = False  # after "Fatal Python error": the dying process's thread dump
        self.more = False  # inside a runtime message that continues on the next lines
        self.thread = threading.Thread(target=self._run, daemon=True, name="jaxim-relay")
        self.thread.start()

    def _run(self):
        out = sys.stderr
        pending = b""
        while True:
            block = os.read(self.stream.fileno(), 65536)
            if not block:
                break
            pending += block
            # a line ends at \n or \r (a progress bar redraws itself with \r)
            parts = re.split(rb"(?<=[\r\n])", pending)
            pending = parts.pop()
            for raw in parts:
                self._line(raw.decode("utf-8", "replace"), out)
        if pending:
            self._line(pending.decode("utf-8", "replace"), out)

    def _line(self, line: str, out):
        if line.rstrip("\r\n") == JOINED:
            self.joined.set()
            return
        if _DYING.match(line):
            self.dump = True
        runtime = _RUNTIME_LINE.match(line)
        if self.more and not runtime and (line.startswith(("== ", f"{self.prog}: ", "   ["))):
            self.more = False  # the study's own output again
        if not self.show_all and (self.dump or runtime or self.more):
            self.log.append(line.rstrip("\r\n"))
            del self.log[:-400]
            if runtime:  # a message that goes on below (the tasks it lost, one a line)
                self.more = line.rstrip().endswith(":")
            return
        if line.startswith(f"{self.prog}: "):
            self.said = True
        try:
            out.write(line)
            out.flush()
        except (OSError, ValueError):
            pass


def supervise(prog: str, args, argv: list[str], timeout_s: float | None = None) -> int:
    """Run the study ``argv`` in a child process and return the exit code for this command:
    the child's own (its error lines pass through), or, for a child the runtime aborted or a
    signal ended, 1 after one line from :func:`explain` (130 for Ctrl-C, 143 for SIGTERM)."""
    if timeout_s is None:
        timeout_s = startup_timeout()  # checked with the arguments
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    path = os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH")) if p)
    # the child runs this same jaxim, and its lines keep their order with the parent's
    env = dict(os.environ, **{CHILD_ENV: str(os.getpid()), "PYTHONUNBUFFERED": "1",
                              "PYTHONPATH": path})
    # its own process group, so a Ctrl-C at the terminal reaches it once, through the parent
    group = {"process_group": 0} if sys.version_info >= (3, 11) else {"start_new_session": True}
    child = subprocess.Popen([sys.executable, "-m", "jaxim.study", *argv], env=env,
                             stderr=subprocess.PIPE, **group)
    relay = _Relay(child.stderr, bool(os.environ.get("JAXIM_TRACEBACK")), prog)
    forwarded: list[tuple[int, float]] = []  # (signal, when)

    def forward(signum, frame):  # the child has its own process group: hand the signal on
        forwarded.append((signum, time.monotonic()))
        try:  # JAX's runtime catches SIGTERM (to note a preemption) and runs on: kill instead
            child.send_signal(signal.SIGINT if signum == signal.SIGINT else signal.SIGKILL)
        except OSError:
            pass

    old = {s: signal.signal(s, forward) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        rc = _wait(child, relay, forwarded, startup_s=3 * timeout_s + 30)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    relay.thread.join(5.0)
    if forwarded:
        stop = forwarded[0][0]
        if not relay.said:
            print(f"{prog}: stopped; --resume continues", file=sys.stderr, flush=True)
        return 130 if stop == signal.SIGINT else 128 + stop
    if rc == "startup":
        rc = -int(signal.SIGABRT)  # killed here, as the runtime would have aborted it
    elif rc >= 0 and rc != 134:
        return rc
    if not relay.said:  # an abort that raced the child's own line needs no second one
        line = explain(args, rc, relay.joined.is_set(), relay.log, timeout_s)
        print(f"{prog}: error: {line}", file=sys.stderr, flush=True)
    return 1


def _wait(child, relay, forwarded, startup_s: float):
    """The child's return code; ``"startup"`` when it did not join within ``startup_s`` (it
    is killed then); a child that outlives a forwarded signal by :data:`GRACE_S` is killed."""
    start = time.monotonic()
    while True:
        try:
            return child.wait(timeout=0.2)
        except subprocess.TimeoutExpired:
            pass
        now = time.monotonic()
        if not relay.joined.is_set() and not forwarded and now - start > startup_s:
            child.kill()
            child.wait()
            return "startup"
        if forwarded and now - forwarded[0][1] > GRACE_S:
            child.kill()
