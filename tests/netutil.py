"""Test helper: the TCP ports this machine listens on (to prove our runs open none)."""


def listening_ports():
    """TCP ports in LISTEN state (IPv4 and IPv6), from /proc/net/tcp*."""
    ports = set()
    for fn in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(fn).read().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            parts = ln.split()
            if len(parts) > 3 and parts[3] == "0A":
                ports.add(int(parts[1].rsplit(":", 1)[1], 16))
    return ports
