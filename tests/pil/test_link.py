"""The firmware image's rules and the link's failures, on small controllers
written here: a firmware that faults or hangs gives a clear error and QEMU is
killed, a frame out of order is refused, double arithmetic in the float build
and an unknown machine are refused, a missing QEMU names the apt command."""
from __future__ import annotations

import os
import struct
import sys
import zlib
from dataclasses import dataclass
from types import SimpleNamespace

import pytest

from cosim.pil import link as link_module
from cosim.pil.firmware import MACHINES, FirmwareError, build_firmware
from cosim.pil.link import INSTALL, FirmwareLink, PILError
from cosim.pil.run import FirmwareBlock
from tests.pil.toolchain import toolchain

HEADER = """typedef float qc_real;
#define QC_N_INPUTS 2
#define QC_N_OUTPUTS 1
typedef struct { qc_real sum; } qc_state;
void qc_init(qc_state *s);
int qc_step(qc_state *s, qc_real t, const qc_real in[QC_N_INPUTS], qc_real out[QC_N_OUTPUTS]);
"""
#: qc_step's body after ``s->sum += in[0] + in[1];``: 0 the sum, or a fault,
#: a hang, or double arithmetic once in[0] > 0.5
BODIES = {"sum": "", "fault": '__asm volatile("udf #0");', "hang": "for (;;) {}",
          "double": "volatile double d = s->sum; out[0] = (qc_real)(d / 3.0);",
          "broken": "this is not C"}
#: a peer in QEMU's place that breaks the protocol as its argument says
PEER = """import struct, sys, zlib
mode = sys.argv[1]
inp, out = open("pil.in", "rb", buffering=0), open("pil.out", "wb", buffering=0)
def send(body, crc=None):
    out.write(body + struct.pack("<I", zlib.crc32(body) if crc is None else crc))
send(struct.pack("<4s6I", b"QCHX" if mode == "magic" else b"QCHI", 2, 1, 4, 3, 32003, 10000),
     0 if mode == "crc" else None)
inp.read(24)
send(struct.pack("<4sIiIIf", b"QCOU", 9 if mode == "seq" else 0, 0, 0, 0, 3.0))
inp.read(24)  # the end frame
sys.exit(1)
"""


@dataclass(frozen=True)
class Small:
    """A controller module's contract, as cosim.ccode.controller writes it."""

    body: str
    prefix: str = "qc"
    precision: str = "float"
    period: float = 1e-3
    inputs: tuple[str, ...] = ("a", "b")
    output_columns: tuple[str, ...] = ("sum",)
    blocks: tuple[str, ...] = ("sum",)

    def files(self) -> dict[str, str]:
        source = ('#include "qc.h"\nvoid qc_init(qc_state *s) { s->sum = 0.0f; }\n'
                  "int qc_step(qc_state *s, qc_real t, const qc_real in[QC_N_INPUTS], "
                  "qc_real out[QC_N_OUTPUTS]) {\n    (void)t;\n    s->sum += in[0] + in[1];\n"
                  f"    out[0] = s->sum;\n    if (in[0] > 0.5f) {{ {BODIES[self.body]} }}\n"
                  "    return 0;\n}\n")
        return {"qc.h": HEADER, "qc.c": source}


def _link(body: str, tmp_path, timeout: float = 5.0) -> FirmwareLink:
    toolchain()
    fw = build_firmware(Small(body), "mps2-an386", folder=tmp_path)
    return FirmwareLink(fw.elf, "mps2-an386", fw.machine.icount_shift, 2, 1, timeout=timeout)


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False  # pragma: no cover - the assertion fails


def test_the_frames_go_both_ways_and_out_of_order_is_refused(tmp_path):
    with _link("sum", tmp_path) as link:
        assert [link.step(k, 0.0, (0.25, 0.5)).outputs[0] for k in range(3)] == [0.75, 1.5, 2.25]
        assert link.step(0, 0.0, (0.25, 0.0)).outputs[0] == 0.25  # seq 0: qc_init again
        pid = link.proc.pid
        with pytest.raises(PILError, match="refused frame 7: a sequence number out of order"):
            link.step(7, 0.0, (0.0, 0.0))
        assert link.proc is None and _gone(pid)


def test_a_reply_written_just_before_qemu_stopped_is_read_before_the_stop_is_said():
    """The firmware writes its refusal and exits at once: the host may see
    QEMU gone before it has read the reply (no QEMU needed)."""
    link = FirmwareLink("unused.elf", "mps2-an386", 0, 2, 1, timeout=1.0)
    read, write = os.pipe()
    os.set_blocking(read, False)
    body = b"refusal!"
    os.write(write, body + struct.pack("<I", zlib.crc32(body)))
    link._read, link.proc = read, SimpleNamespace(poll=lambda: 1, returncode=1)
    try:
        assert link._frame(len(body) + 4, "the reply to frame 7") == (body,)
        with pytest.raises(PILError, match=r"QEMU stopped \(status 1\) while the host waited "
                                           r"for the next frame: no output"):
            link._frame(8, "the next frame")
    finally:
        os.close(read)
        os.close(write)


@pytest.mark.parametrize("body, message", [
    ("fault", r"QEMU stopped \(status 1\) while the host waited for the reply to frame 1: "
              r"pil firmware: fault"),
    ("hang", r"no answer from the firmware in 1 s while the host waited for the reply to "
             r"frame 1 \(QEMU killed\)")])
def test_a_firmware_that_faults_or_hangs_is_an_error_and_qemu_is_killed(tmp_path, body, message):
    link = _link(body, tmp_path, timeout=1.0)
    link.start()
    pid = link.proc.pid
    assert link.step(0, 0.0, (0.0, 1.0)).outputs[0] == 1.0
    with pytest.raises(PILError, match=message):
        link.step(1, 1e-3, (1.0, 0.0))
    assert link.proc is None and _gone(pid) and link.folder is None


def test_double_arithmetic_in_the_float_build_is_refused(tmp_path):
    toolchain()
    with pytest.raises(FirmwareError, match=r"calls double-precision helpers: \[.*'__aeabi_ddiv'"):
        build_firmware(Small("double"), folder=tmp_path)


def test_an_unknown_machine_and_prefix_are_refused(tmp_path):
    with pytest.raises(FirmwareError, match="unknown machine 'stm32': one of mps2-an386, "
                                            "netduinoplus2"):
        build_firmware(Small("sum"), "stm32", folder=tmp_path)
    with pytest.raises(FirmwareError, match="the module's prefix is 'ctl'"):
        build_firmware(Small("sum", prefix="ctl"), folder=tmp_path)


def test_a_missing_qemu_or_compiler_names_the_apt_command(tmp_path, monkeypatch):
    monkeypatch.setattr(link_module, "QEMU", "no-such-qemu-system-arm")
    with pytest.raises(PILError, match="no-such-qemu-system-arm is missing: " + INSTALL):
        FirmwareLink(tmp_path / "app.elf", "mps2-an386", 6, 2, 1).start()
    monkeypatch.setattr("cosim.pil.firmware.CC", "no-such-arm-gcc")
    with pytest.raises(FirmwareError, match="no-such-arm-gcc is missing: apt-get"):
        build_firmware(Small("sum"), folder=tmp_path)


def test_a_controller_that_does_not_fit_the_flash_is_refused(tmp_path, monkeypatch):
    toolchain()
    small = MACHINES["netduinoplus2"].__class__(**{**MACHINES["netduinoplus2"].__dict__,
                                                    "flash_bytes": 1024})
    monkeypatch.setitem(MACHINES, "netduinoplus2", small)
    with pytest.raises(FirmwareError, match="does not fit netduinoplus2's 1 KiB of flash"):
        build_firmware(Small("sum"), "netduinoplus2", folder=tmp_path)


def test_the_hello_is_checked_against_the_controller(tmp_path):
    link = _link("sum", tmp_path)
    link.n_outputs = 3
    with pytest.raises(PILError, match=r"built for another controller: \(firmware, host\) "
                                       r"\{'n_outputs': \(1, 3\)\}"):
        link.start()
    assert link.proc is None


def test_a_step_over_budget_is_reported(tmp_path):
    toolchain()
    fw = build_firmware(Small("sum", period=1e-8), folder=tmp_path)  # 1 instruction's budget
    assert fw.budget_instructions == 1
    small = Small("sum")
    with FirmwareLink(fw.elf, "mps2-an386", fw.machine.icount_shift, 2, 1) as link:
        block = FirmwareBlock(link, small, ("sum",))
        assert block.step(0.0, 0.5, 0.25) == (0.75,) and block.step(1e-3, 0.0, 1.0) == (1.75,)
    assert block.over_budget == [0.0, 1e-3] and min(block.ticks) > fw.budget_ticks


def test_a_compiler_error_is_reported(tmp_path):
    toolchain()
    with pytest.raises(FirmwareError, match="(?s)arm-none-eabi-gcc .* failed in .*this is not C"):
        build_firmware(Small("broken"), folder=tmp_path)
    assert not list(tmp_path.glob("fw-*"))


@pytest.mark.parametrize("mode, message", [
    ("magic", "the firmware's first frame is not a hello: b'QCHX'"),
    ("crc", "the hello frame has a bad checksum"),
    ("seq", r"reply 9 \(b'QCOU'\) to frame 0: out of step"),
    ("exit", "QEMU exited with status 1 after the end frame")])
def test_a_peer_that_breaks_the_protocol_is_an_error(tmp_path, monkeypatch, mode, message):
    peer = tmp_path / "peer.py"
    peer.write_text(PEER)
    monkeypatch.setattr(link_module, "QEMU", sys.executable)
    monkeypatch.setattr(FirmwareLink, "command", lambda self: [sys.executable, str(peer), mode])
    link = FirmwareLink(tmp_path / "app.elf", "mps2-an386", 6, 2, 1, timeout=5.0)
    with pytest.raises(PILError, match=message):
        with link:
            link.step(0, 0.0, (1.0, 2.0))
    assert link.proc is None and link.folder is None and link.log() == ""
