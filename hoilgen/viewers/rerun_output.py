"""Where logged sequences go: an ``.rrd`` file, or Rerun's web viewer served on 127.0.0.1.

The web viewer is Rerun's own command (``python -m rerun --serve-web``, in its own process group) serving a
temporary ``.rrd`` file on the loopback interface only; it runs until Ctrl-C or SIGTERM, which stop it with the
usual one line.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

from hoilgen import console
from hoilgen.errors import UserError
from hoilgen.viewers import rerun_log
from hoilgen.viewers.optional import require
from hoilgen.output_file import written_whole
from hoilgen.viewers.sequence import SequenceFrames

HOST = "127.0.0.1"
START_TIMEOUT_S = 60.0
T = TypeVar("T")


def save_rrd(sequences: Sequence[SequenceFrames], out: str | os.PathLike[str], options: rerun_log.LogOptions,
             overwrite: bool = False) -> tuple[Path, list[str]]:
    """Log ``sequences`` into the Rerun file ``out``; returns it and the notes on what could not be shown."""
    rr = require("rerun", "hoilgen view")
    return write_rrd(out, rerun_log.recording(rr, "hoilgen", sequences),
                     lambda rec: rerun_log.log_sequences(rr, rec, sequences, options),
                     blueprint=rerun_log.blueprint(require("rerun.blueprint", "hoilgen view"), sequences),
                     overwrite=overwrite)


def write_rrd(out: str | os.PathLike[str], rec: Any, log: Callable[[Any], T], blueprint: Any = None,
              overwrite: bool = False) -> tuple[Path, T]:
    """Run ``log(rec)`` with the recording ``rec`` streaming into the file ``out`` (replaced only with
    ``overwrite``; the file appears only when complete); returns it and what ``log`` returned."""
    with written_whole(out, overwrite) as partial:
        rec.save(str(partial), default_blueprint=blueprint)
        result = log(rec)
        rec.flush()
        rec.disconnect()
    return Path(out), result


def serve_web(sequences: Sequence[SequenceFrames], options: rerun_log.LogOptions, port: int,
              report: Callable[[str], None] = print) -> None:
    """Serve the sequences in Rerun's web viewer at ``http://127.0.0.1:PORT`` until interrupted; ``report``
    gets the notes and then the viewer's address."""
    _check_free(port)
    with tempfile.TemporaryDirectory(prefix="hoilgen-view-") as folder:
        rrd, notes = save_rrd(sequences, Path(folder) / "view.rrd", options)
        for note in notes:
            report(note)
        grpc = _free_port()
        command = [sys.executable, "-m", "rerun", "--serve-web", "--bind", HOST, "--port", str(grpc),
                   "--web-viewer-port", str(port), str(rrd)]
        log = Path(folder) / "rerun.log"
        with open(log, "wb") as fh:
            viewer = subprocess.Popen(command, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      start_new_session=True)
        try:
            with console.interruptible():
                _wait_listening(viewer, port, log)
                report(f"Rerun web viewer: http://{HOST}:{port}/?url=rerun%2Bhttp%3A%2F%2F{HOST}%3A{grpc}%2Fproxy "
                       "(Ctrl-C stops it)")
                status = viewer.wait()
            raise UserError(f"the Rerun web viewer stopped (exit status {status}): {_last_line(log)}")
        finally:
            _stop(viewer)


def _stop(viewer: subprocess.Popen[bytes]) -> None:
    """Stop the viewer's process group (``python -m rerun`` runs the viewer binary as its child)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(viewer.pid, sig)
        except ProcessLookupError:
            break
        try:
            viewer.wait(10)
            break
        except subprocess.TimeoutExpired:
            continue
    viewer.wait()


def _check_free(port: int) -> None:
    if not 1 <= port <= 65535:
        raise UserError(f"--port {port}: expected a TCP port, 1-65535")
    with socket.socket() as s:
        try:
            s.bind((HOST, port))
        except OSError as exc:
            raise UserError(f"--port {port}: cannot listen on {HOST}:{port} ({exc.strerror or exc}); "
                            "pick another port") from None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def _wait_listening(viewer: subprocess.Popen[bytes], port: int, log: Path) -> None:
    """Return once the web viewer accepts connections on ``port``; a UserError if it exits or never does."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if viewer.poll() is not None:
            raise UserError(f"the Rerun web viewer did not start (exit status {viewer.returncode}): {_last_line(log)}")
        with socket.socket() as s:
            if s.connect_ex((HOST, port)) == 0:
                return
        time.sleep(0.2)
    raise UserError(f"the Rerun web viewer did not listen on {HOST}:{port} within {START_TIMEOUT_S:g} s")


def _last_line(log: Path) -> str:
    lines = log.read_text(errors="replace").strip().splitlines()
    return lines[-1] if lines else "no output"
