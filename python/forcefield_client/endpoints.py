"""Default endpoints and names of a forcefield service (docs/protocol.md, "Endpoints and names")."""

import os
import re
from typing import NamedTuple

_NAME_RE = re.compile(r"[A-Za-z0-9_.-]{1,31}")


class Endpoints(NamedTuple):
    """Where a service listens: ZeroMQ addresses of its two planes and its shm segment name."""

    ingest: str   # ZeroMQ PULL at the service (PUSH here): depth frames
    control: str  # ZeroMQ REP at the service (REQ here): JSON requests
    segment: str  # POSIX shared-memory name of the real-time plane, with its leading "/"


def check_service_name(name, what="name"):
    """Returns `name` if it is a valid service or set name: 1 ... 31 bytes of [A-Za-z0-9_.-].

    Raises TypeError if it is not a str, ValueError (naming `what`) if it breaks the rule.
    """
    if not isinstance(name, str):
        raise TypeError(f"{what} must be a str of 1 ... 31 characters [A-Za-z0-9_.-], got {type(name).__name__}")
    if not _NAME_RE.fullmatch(name):
        raise ValueError(f"{what} {name!r} must be 1 ... 31 characters of [A-Za-z0-9_.-]")
    return name


def runtime_dir():
    """The runtime folder the service's ipc endpoints live in.

    `$XDG_RUNTIME_DIR/forcefield` where XDG_RUNTIME_DIR is set (and not empty, as the XDG base
    directory specification reads an empty value as unset), else `/tmp/forcefield-<uid>`. The
    service creates it (mode 0700); this function only computes the path.
    """
    xdg = os.environ.get("XDG_RUNTIME_DIR")
    if xdg:
        return os.path.join(xdg, "forcefield")
    return f"/tmp/forcefield-{os.getuid()}"


def default_endpoints(name="default"):
    """The endpoints of the service named `name` with default options on both sides.

    Returns Endpoints(ingest="ipc://<runtime folder>/<name>.ingest",
    control="ipc://<runtime folder>/<name>.control", segment="/forcefield-<uid>-<name>"), the
    runtime folder as runtime_dir() computes it. Raises ValueError for a name outside
    [A-Za-z0-9_.-]{1,31}.
    """
    check_service_name(name, "service name")
    folder = runtime_dir()
    return Endpoints(
        ingest=f"ipc://{folder}/{name}.ingest",
        control=f"ipc://{folder}/{name}.control",
        segment=f"/forcefield-{os.getuid()}-{name}",
    )
