"""Plant FMUs whose binary misbehaves: the project's FMI 2.0 plant with
``fmi2Instantiate`` or ``fmi2DoStep`` wrapped so that, at a chosen call, it
aborts, writes through a null pointer, calls ``_exit(3)`` or never returns
(or, with a marker file, crashes the first time only, or again in every
later process once it crashed).

:func:`crashing_fmu` compiles ``fmu/src`` (``model.c``, ``fmi_common.c``,
and ``fmi2.c`` with those two functions renamed ``real_...``) together with
the wrapper below, and packs the binary with the plant's own
``modelDescription.xml``: to every check short of running it, the FMU is the
plant. Built once per (when, how) and process.
"""
from __future__ import annotations

import functools
import subprocess
import tempfile
import zipfile
from pathlib import Path

from fmu.build import SOURCE_DIR, build_fmu, find_compiler, fmi_header_dir, platform_folder

#: what the faulty call does
FAULTS = {
    "abort": "abort()",
    "segfault": "*(volatile int *)0 = 1",
    "exit": "_exit(3)",
    "hang": "for (;;) pause()",
    # a segfault the first time only: the file named by $CRASHING_FMU_MARK marks it done
    "once": "if (!marked()) { mark(); *(volatile int *)0 = 1; }",
    # a segfault, and once it happened (the file marks it) in every later step but the first
    "again": "mark(); *(volatile int *)0 = 1",
    # not a fault: the step waits until the file named by $CRASHING_FMU_RELEASE exists
    "wait": "const char *f = getenv(\"CRASHING_FMU_RELEASE\"); "
            "while (f && access(f, F_OK) != 0) usleep(1000)",
}

WRAPPER = r"""
#include <fcntl.h>
#include <signal.h>
#include <stdlib.h>
#include <unistd.h>
#include "fmi2Functions.h"
#undef fmi2Instantiate
#define fmi2Instantiate real_fmi2Instantiate
#undef fmi2DoStep
#define fmi2DoStep real_fmi2DoStep
#include "fmi2.c"
#undef fmi2Instantiate
#undef fmi2DoStep

/* AT: 0 = in fmi2Instantiate, N > 0 = in the N-th fmi2DoStep of the process;
   AT_TIME >= 0: in every fmi2DoStep from that communication point (s) on */
static long steps = 0;

static int marked(void) {
    const char *f = getenv("CRASHING_FMU_MARK");
    return f && access(f, F_OK) == 0;
}

static void mark(void) {
    const char *f = getenv("CRASHING_FMU_MARK");
    if (f) { close(open(f, O_CREAT | O_WRONLY, 0644)); }
}

FMI2_Export fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String location,
                                          const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean logging) {
    if (AT == 0) { FAULT; }
    return real_fmi2Instantiate(name, type, guid, location, functions, visible, logging);
}

FMI2_Export fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean last) {
    if (++steps == AT || (AT_TIME >= 0 && t >= AT_TIME) || (AGAIN && steps > 1 && marked())) {
        FAULT;
    }
    return real_fmi2DoStep(c, t, h, last);
}
"""


@functools.cache
def crashing_fmu(at: int, how: str, at_time: float = -1.0) -> Path:
    """The plant FMU (FMI 2.0) whose ``at``-th ``fmi2DoStep`` in a process (0:
    ``fmi2Instantiate``; -1: none), and with ``at_time`` >= 0 every
    ``fmi2DoStep`` from that time (s) on, does the fault ``how`` (a key of
    :data:`FAULTS`): a run shorter than ``at_time`` completes."""
    good = build_fmu()
    work = Path(tempfile.mkdtemp(prefix="crashing-fmu-"))
    (work / "wrapper.c").write_text(WRAPPER)
    folder, suffix = platform_folder(2)
    library = work / f"Quadcopter{suffix}"
    subprocess.run([find_compiler(), "-std=gnu99", "-O1", "-fPIC", "-shared",
                    f"-DAT={at}", f"-DAT_TIME={at_time!r}", f"-DAGAIN={int(how == 'again')}",
                    f"-DFAULT={FAULTS[how]}", f"-I{SOURCE_DIR}",
                    f"-I{fmi_header_dir(2)}", str(SOURCE_DIR / "model.c"),
                    str(SOURCE_DIR / "fmi_common.c"), str(work / "wrapper.c"),
                    "-o", str(library), "-lm"], check=True, capture_output=True)
    binary = f"binaries/{folder}/Quadcopter{suffix}"
    fmu = work / f"{how}-at-{at}{f'-from-{at_time:g}s' if at_time >= 0 else ''}.fmu"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(fmu, "w") as zout:
        for info in zin.infolist():
            data = library.read_bytes() if info.filename == binary else zin.read(info.filename)
            zout.writestr(info.filename, data)
    return fmu
