"""The host side of the PIL link: QEMU running a firmware image, and the
frame exchange with it over semihosting.

The firmware (``cosim/pil/firmware/main.c``) opens two host files through
semihosting, ``pil.in`` (it reads) and ``pil.out`` (it writes), in QEMU's
working folder. :class:`FirmwareLink` makes both named pipes in a fresh
temporary folder, starts QEMU there, and exchanges one frame each way per
control step. Every frame is little-endian with a magic word, a sequence
number and a CRC-32 (zlib's) of the bytes before it::

    hello  (firmware -> host, once)  "QCHI" n_inputs n_outputs real_size
                                     empty_ticks calibration_ticks calibration_loops crc
    input  (host -> firmware)        "QCIN" seq t in[n_inputs] crc        (seq 0: qc_init first)
    end    (host -> firmware)        "QEND" seq 0...0 crc                 (the input's size)
    output (firmware -> host)        "QCOU" seq status ticks flags out[n_outputs] crc

``status`` is ``qc_step``'s (0, or k > 0: block k-1 met a non-finite
input), or -1 (the firmware received a bad frame) or -2 (a sequence number
out of order); ``ticks`` the SysTick ticks ``qc_step`` took; ``flags`` bit 0
a step over the firmware's budget. Every read has a timeout, and QEMU is
killed on any error (a timeout, a bad frame, QEMU exiting): no process is
left behind.
"""
from __future__ import annotations

import os
import select
import shutil
import struct
import subprocess
import tempfile
import time
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["PILError", "Reply", "FirmwareLink", "QEMU", "INSTALL", "MAGIC"]

#: the emulator, and how to install it with the tool chain (Debian)
QEMU = "qemu-system-arm"
INSTALL = ("apt-get update && apt-get install -y gcc-arm-none-eabi libnewlib-arm-none-eabi "
           "qemu-system-arm")
#: the frames' magic words
MAGIC = {"hello": b"QCHI", "input": b"QCIN", "end": b"QEND", "output": b"QCOU"}
HELLO = struct.Struct("<4s6I")
#: the statuses the firmware gives to a frame it refuses
REFUSED = {-1: "a bad frame (magic or checksum)", -2: "a sequence number out of order"}


class PILError(RuntimeError):
    """The firmware or QEMU failed: it stopped, hung, or sent a bad frame."""


@dataclass(frozen=True)
class Reply:
    """One output frame: ``qc_step``'s status, the SysTick ticks it took, the
    flags (bit 0: over budget) and the outputs."""

    seq: int
    status: int
    ticks: int
    flags: int
    outputs: np.ndarray


class FirmwareLink:
    """QEMU running ``elf`` on ``machine``, linked to the host by two pipes.

    Parameters
    ----------
    elf : the firmware image
    machine : QEMU's machine (``-M``)
    icount_shift : QEMU's ``-icount shift``: each instruction takes 2**shift ns
        of virtual time
    n_inputs, n_outputs : the controller's sizes (checked against the hello frame)
    precision : ``"float"`` or ``"double"`` (the frames' reals)
    timeout : s, the longest wait for any frame
    """

    def __init__(self, elf: str | Path, machine: str, icount_shift: int, n_inputs: int,
                 n_outputs: int, precision: str = "float", timeout: float = 10.0) -> None:
        self.elf, self.machine, self.shift = Path(elf).resolve(), machine, icount_shift
        self.timeout = timeout
        code = "f" if precision == "float" else "d"
        self.dtype = np.dtype("<f4" if code == "f" else "<f8")
        self.n_inputs, self.n_outputs = n_inputs, n_outputs
        self._in = struct.Struct(f"<4sI{1 + n_inputs}{code}")
        self._out = struct.Struct(f"<4sIiII{n_outputs}{code}")
        self.proc: subprocess.Popen | None = None
        self.folder: Path | None = None
        self.hello: dict[str, int] = {}

    def command(self) -> list[str]:
        """QEMU's command line."""
        return [QEMU, "-M", self.machine, "-display", "none", "-monitor", "none",
                "-serial", "none", "-semihosting-config", "enable=on,target=native",
                "-icount", f"shift={self.shift}", "-kernel", str(self.elf)]

    def start(self) -> dict[str, int]:
        """Start QEMU and read the hello frame (its sizes checked); the hello's fields."""
        if shutil.which(QEMU) is None:
            raise PILError(f"{QEMU} is missing: {INSTALL}")
        self.folder = Path(tempfile.mkdtemp(prefix="quadcosim-pil-"))
        try:
            for name in ("pil.in", "pil.out"):
                os.mkfifo(self.folder / name)
            # read-write ends: neither open blocks, and neither side sees an
            # end of file while the other is starting
            self._write = os.open(self.folder / "pil.in", os.O_RDWR)
            self._read = os.open(self.folder / "pil.out", os.O_RDWR | os.O_NONBLOCK)
            with open(self.folder / "qemu.log", "wb") as log:
                self.proc = subprocess.Popen(self.command(), cwd=self.folder, stdin=subprocess.DEVNULL,
                                             stdout=log, stderr=subprocess.STDOUT)
            body, = self._frame(HELLO.size + 4, "the hello frame")
            magic, *fields = HELLO.unpack(body)
            if magic != MAGIC["hello"]:
                raise PILError(f"the firmware's first frame is not a hello: {magic!r}")
            self.hello = dict(zip(("n_inputs", "n_outputs", "real_size", "empty_ticks",
                                   "calibration_ticks", "calibration_loops"), fields))
            want = {"n_inputs": self.n_inputs, "n_outputs": self.n_outputs,
                    "real_size": self.dtype.itemsize}
            wrong = {k: (self.hello[k], v) for k, v in want.items() if self.hello[k] != v}
            if wrong:
                raise PILError(f"the firmware was built for another controller: (firmware, host) "
                               f"{wrong}")
        except BaseException:
            self.close(kill=True)
            raise
        return self.hello

    def step(self, seq: int, t: float, inputs) -> Reply:
        """Send one input frame and return the firmware's reply (QEMU killed on any error)."""
        try:
            body = self._in.pack(MAGIC["input"], seq, t, *inputs)
            self._send(body)
            raw, = self._frame(self._out.size + 4, f"the reply to frame {seq}")
            magic, got, status, ticks, flags, *out = self._out.unpack(raw)
            if magic != MAGIC["output"] or got != seq:
                raise PILError(f"reply {got} ({magic!r}) to frame {seq}: out of step")
            if status in REFUSED:
                raise PILError(f"the firmware refused frame {seq}: {REFUSED[status]}")
        except BaseException:
            self.close(kill=True)
            raise
        return Reply(seq, status, ticks, flags, np.array(out, dtype=self.dtype))

    def close(self, kill: bool = False) -> int | None:
        """Send the end frame (unless ``kill``), wait for QEMU to exit (killed
        after ``timeout``), remove the pipes; QEMU's exit status."""
        proc, self.proc = self.proc, None
        status = None
        if proc is not None:
            if not kill and proc.poll() is None:
                try:
                    self._send(self._in.pack(MAGIC["end"], 0, 0.0, *[0.0] * self.n_inputs))
                except OSError:  # pragma: no cover - QEMU closed its end between poll and write
                    pass
            try:
                status = proc.wait(timeout=0.1 if kill else self.timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                status = proc.wait()
        for fd in ("_write", "_read"):
            if hasattr(self, fd):
                os.close(getattr(self, fd))
                delattr(self, fd)
        if self.folder is not None:
            shutil.rmtree(self.folder, ignore_errors=True)
            self.folder = None
        return status

    def __enter__(self) -> "FirmwareLink":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        status = self.close(kill=exc[0] is not None)
        if exc[0] is None and status not in (0, None):
            raise PILError(f"QEMU exited with status {status} after the end frame")

    def log(self) -> str:
        """The last lines QEMU (and the firmware, over semihosting) printed."""
        path = self.folder / "qemu.log" if self.folder is not None else None
        if path is None or not path.is_file():
            return ""
        return path.read_text(errors="replace").strip()[-2000:]

    def _send(self, body: bytes) -> None:
        os.write(self._write, body + struct.pack("<I", zlib.crc32(body)))

    def _available(self, most: int, wait: float) -> bytes:
        """At most ``most`` bytes the firmware wrote, waiting up to ``wait`` s (b"": none)."""
        ready, _, _ = select.select([self._read], [], [], wait)
        return os.read(self._read, most) if ready else b""

    def _frame(self, size: int, what: str) -> tuple[bytes, ...]:
        """The next ``size`` bytes from the firmware, their CRC checked: (body,)."""
        data = b""
        deadline = time.monotonic() + self.timeout
        while len(data) < size:
            left = deadline - time.monotonic()
            # asked before reading: all that a stopped QEMU wrote (a refusal's reply) is read
            stopped = self.proc.poll() is not None
            chunk = self._available(size - len(data), 0.0 if stopped else min(max(left, 0.0), 0.05))
            data += chunk
            if chunk:
                continue
            if stopped:
                raise PILError(f"QEMU stopped (status {self.proc.returncode}) while the host "
                               f"waited for {what}: {self.log() or 'no output'}")
            if left <= 0:
                raise PILError(f"no answer from the firmware in {self.timeout:g} s while the "
                               f"host waited for {what} (QEMU killed)")
        body, crc = data[:-4], struct.unpack("<I", data[-4:])[0]
        if zlib.crc32(body) != crc:
            raise PILError(f"{what} has a bad checksum")
        return (body,)
