"""What the benchmark scripts share: how busy the machine is."""
import os


def busy_s():
    """CPU seconds the whole machine has been busy so far (Linux), or None."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:9]]
    except OSError:
        return None
    return (sum(f) - f[3] - f[4]) / os.sysconf("SC_CLK_TCK")
