"""Build the firmware (application layer + generated core + host HAL) as a host library."""

from __future__ import annotations

from pathlib import Path

from ..core.cbuild import build_library

#: the firmware tree of the repository (the package is used from a checkout)
FIRMWARE_DIR = Path(__file__).resolve().parents[2] / "firmware"
#: on top of cbuild.HOST_CFLAGS: the firmware is also -Wconversion clean; the host library
#: counts the CRC work (FW_HOST_COUNTERS: fw_host_crc_updates, for the work-bound tests)
FIRMWARE_FLAGS = ("-Wconversion", "-DFW_HOST_COUNTERS")


def firmware_sources(core_sources: dict[str, str] | None = None, *, host: bool = True,
                     fuzz_main: bool = False) -> dict[str, str]:
    """file name -> text: firmware/src, firmware/host (if ``host``) and the core.

    ``core_sources`` are the generated core files (``lce_core.[ch]``, ``lce_math.[ch]``);
    default: ``firmware/generated``.
    """
    out: dict[str, str] = {}
    folders = [FIRMWARE_DIR / "src"] + ([FIRMWARE_DIR / "host"] if host else [])
    for folder in folders:
        for p in sorted(folder.iterdir()):
            if p.suffix in (".c", ".h"):
                out[p.name] = p.read_text()
    if core_sources is None:
        import json

        from ..codegen.generate import MANIFEST
        from ..core.ctypes_core import check_sources

        gen = FIRMWARE_DIR / "generated"
        core_sources = {p.name: p.read_text() for p in sorted(gen.iterdir()) if p.suffix in (".c", ".h")}
        check_sources(core_sources, json.loads((gen / MANIFEST).read_text()), f"the sources in {gen}")
    out.update(core_sources)
    return out


def build_firmware(core_sources: dict[str, str] | None = None, extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile the firmware for the host (cached by content); the shared library's path."""
    return build_library(firmware_sources(core_sources), FIRMWARE_FLAGS + tuple(extra_flags))
