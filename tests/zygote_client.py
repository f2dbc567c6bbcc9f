"""The process a test holds for a child forked by tests/zygote.py (read its docstring): started with
``python -S`` (the standard library only, ~0.01 s of CPU), it hands its stdio to the zygote, forwards the signals
it gets and ends as the child ended.

    python -S tests/zygote_client.py SOCKET KIND ARGV...
"""

import json
import os
import signal
import socket
import struct
import sys

FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2)
MAX_LINE = 64  # [bytes] a line from the zygote (`pid N`, `exit W`)


def main() -> None:
    path, kind, argv = sys.argv[1], sys.argv[2], sys.argv[3:]
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    conn.connect(path)
    # signals this process was started with ignored (a background job of a shell ignores SIGINT and SIGQUIT):
    # a cold child would have inherited that, so the forked one is given the same
    ignored = [int(s) for s in FORWARDED if signal.getsignal(s) == signal.SIG_IGN]
    request = {"kind": kind, "argv": argv, "env": dict(os.environ), "cwd": os.getcwd(), "ignored": ignored}
    body = json.dumps(request).encode()
    message = struct.pack(">I", len(body)) + body
    sent = socket.send_fds(conn, [message[:65536]], [0, 1, 2])
    if sent < len(message):  # (a send of nothing to a zygote that has answered and closed fails with EPIPE)
        conn.sendall(message[sent:])
    for signum in FORWARDED:  # a signal that came before this line is the client's own (as for a cold child)
        signal.signal(signum, lambda n, _f: conn.sendall(f"signal {n}\n".encode()))
    buffer = b""
    while True:
        while b"\n" not in buffer:
            try:
                chunk = conn.recv(MAX_LINE)
            except InterruptedError:
                continue
            if not chunk or len(buffer) > MAX_LINE:
                sys.stderr.write("zygote_client: the zygote went away\n")
                os._exit(70)
            buffer += chunk
        line, buffer = buffer.split(b"\n", 1)
        if line == b"cold":  # the request sets what a fork cannot take (PYTHON*, locale): a fresh interpreter
            os.execv(sys.executable, [sys.executable, "-m", "rtcpy", *argv])
        word, value = line.split()
        if word == b"exit":
            end(int(value))


def end(status: int) -> None:
    """End as the child ended: its exit code, or killed by the signal that killed it."""
    if os.WIFSIGNALED(status):
        signum = os.WTERMSIG(status)
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
    os._exit(os.waitstatus_to_exitcode(status) if os.WIFEXITED(status) else 1)


if __name__ == "__main__":
    main()
