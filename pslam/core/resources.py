"""Memory limits checked before a run starts, so that an oversized request fails at once with the
option to change instead of swapping or being killed minutes later.

Callers estimate the bytes their rasters and grids will take (e.g.
:func:`pslam.agent.slam.occupancy_grid.map_memory_bytes`) and call :func:`require_memory`, which
compares the estimate with the memory the system can still give (``MemAvailable`` of
``/proc/meminfo``: free memory plus reclaimable caches) and raises :class:`ResourceLimitError`.
"""
from __future__ import annotations

import os

#: Share of the available memory a single run may plan to use.
MEMORY_SHARE = 0.8


class ResourceLimitError(ValueError):
    """A run would need more memory than the machine has; the message names the option to change."""


def available_memory_bytes() -> int | None:
    """Bytes the system can still give without swapping: ``MemAvailable`` of ``/proc/meminfo``,
    else ``os.sysconf`` free physical pages × page size; None where neither is known."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def resident_memory_mb(pids=("self",)) -> float:
    """Resident memory (``VmRSS``, MB) of the processes ``pids`` together (default: this one);
    Linux ``/proc``, NaN where it cannot be read at all."""
    total, read = 0, False
    for pid in pids:
        try:
            with open(f"/proc/{pid}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1])
                        read = True
        except (OSError, ValueError, IndexError):
            pass
    return total / 1024.0 if read else float("nan")


def format_bytes(n: float) -> str:
    """``n`` bytes as a short human string (binary units: ``'67.1 GiB'``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024.0
    raise AssertionError("unreachable")


def require_memory(need_bytes: float, what: str, change: str, available: int | None = None) -> None:
    """Raise :class:`ResourceLimitError` when ``need_bytes`` exceeds :data:`MEMORY_SHARE` of the
    available memory (``available`` bytes, default :func:`available_memory_bytes`; unknown: no check).

    ``what`` says what needs the memory (``"a 1e-04 m map of 70 m x 70 m with 30 particles"``),
    ``change`` which option to change (``"--resolution or --particles"``).
    """
    avail = available_memory_bytes() if available is None else available
    if avail is None or need_bytes <= MEMORY_SHARE * avail:
        return
    raise ResourceLimitError(f"{what} needs about {format_bytes(need_bytes)} of memory, but only "
                             f"{format_bytes(avail)} is available: change {change}")
