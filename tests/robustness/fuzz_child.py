"""Child process of the argument fuzzer: runs many ``choreocam`` command lines in one interpreter under a memory cap.

Reads ``{"memory": bytes, "timeout": seconds, "cases": [[name, args], ...]}`` as JSON on stdin and prints one JSON
line per case: ``{"name", "code", "stderr", "seconds"}``; ``code`` is ``"timeout"`` or ``"crash: <exception>"``
when a case did not end as the command line promises (an exit code).
"""

from __future__ import annotations

import contextlib
import io
import json
import resource
import signal
import sys
import time


class _Timeout(BaseException):
    pass


def _alarm(signum, frame):  # noqa: ANN001, ANN202
    raise _Timeout


def main() -> None:
    job = json.load(sys.stdin)
    resource.setrlimit(resource.RLIMIT_AS, (job["memory"], job["memory"]))
    from choreocam.cli.main import main as cli

    signal.signal(signal.SIGALRM, _alarm)
    out = sys.stdout
    for name, args in job["cases"]:
        err, junk = io.StringIO(), io.StringIO()
        t0 = time.perf_counter()
        signal.alarm(int(job["timeout"]))
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(junk):
                code: object = cli(args)
        except _Timeout:
            code = "timeout"
        except BaseException as exc:  # noqa: BLE001 - the point: nothing may escape the command line
            code = f"crash: {type(exc).__name__}: {exc}"
        finally:
            signal.alarm(0)
        out.write(json.dumps({"name": name, "code": code, "stderr": err.getvalue()[-4000:],
                              "seconds": round(time.perf_counter() - t0, 3)}) + "\n")
        out.flush()


if __name__ == "__main__":
    main()
