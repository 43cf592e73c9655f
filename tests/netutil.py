"""Test helper: the TCP ports this machine listens on (to prove our runs open none)."""


def listening_ports():
    """TCP ports in LISTEN state (IPv4 and IPv6), from /proc/net/tcp*."""
    return set(_listening_inodes().values())


def _listening_inodes():
    inodes = {}
    for fn in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(fn).read().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            parts = ln.split()
            if len(parts) > 9 and parts[3] == "0A":
                inodes[parts[9]] = int(parts[1].rsplit(":", 1)[1], 16)
    return inodes


def descendants(pid):
    """pid and every process below it (from /proc/*/stat)."""
    import os
    children = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                ppid = int(open("/proc/%s/stat" % d).read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(d))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def ports_of_tree(pid):
    """TCP ports in LISTEN state held by pid or any of its descendants (socket inodes of their
    open files matched against /proc/net/tcp*): machine-wide listeners of other programs do not
    count."""
    import os
    listening = _listening_inodes()
    ports = set()
    for p in descendants(pid):
        try:
            fds = os.listdir("/proc/%d/fd" % p)
        except OSError:
            continue
        for fd in fds:
            try:
                link = os.readlink("/proc/%d/fd/%s" % (p, fd))
            except OSError:
                continue
            if link.startswith("socket:["):
                ino = link[8:-1]
                if ino in listening:
                    ports.add(listening[ino])
    return ports
