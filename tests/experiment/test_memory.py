"""release_memory hands freed heap back to the system: memory that glibc's
free() keeps (chunks below a live one) leaves the resident set."""
import subprocess
import sys

# 60 MB of 2 kB objects (malloc's heap, not obmalloc's arenas), a live one
# allocated after them, then they are freed: free() cannot give the heap's
# middle back, malloc_trim can
PROGRAM = """
import os
from cosim.experiment.memory import release_memory
def rss():
    return int(open("/proc/self/statm").read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6
chunks = [bytes(2000) + bytes([i % 256]) for i in range(30000)]
pin = bytes(2000) + b"pin"
before = rss()
del chunks
freed = rss()
release_memory()
print(before, freed, rss(), len(pin))
"""


def test_the_freed_heap_leaves_the_resident_set():
    out = subprocess.run([sys.executable, "-c", PROGRAM], capture_output=True, text=True,
                         check=True).stdout.split()
    before, freed, released = (float(v) for v in out[:3])
    assert before - freed < 10  # free() alone keeps nearly all of it
    assert freed - released > 40  # handed back
