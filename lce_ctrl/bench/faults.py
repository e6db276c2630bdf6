"""Fault profiles (TOML or built-in names) and the injectors that apply them.

Profile file (every key optional)::

    seed = 1
    [can]            # per JointState frame, at most one fault per frame (probabilities sum <= 1)
    drop = 0.10      # probability the frame never reaches the bus
    duplicate = 0.0  # sent twice back to back       -> assembler 'repeated'
    corrupt = 0.0    # payload cut to 0..7 bytes      -> assembler 'bad_length'
    delay = 0.0      # sent delay_s late              -> 'stale' at the tick, then 'superseded'
    delay_s = 0.010  # must stay below the feedback period (frames are never reordered)
    [sci]            # per vision packet; corrupt + truncate <= 1 (at most one of them)
    corrupt = 0.01   # one byte after LEN flipped     -> parser 'bad_crc'
    truncate = 0.0   # packet cut after 3..n-3 bytes  -> parser 'truncated'
    noise = 0.0      # a burst of noise bytes first   -> parser 'garbage_bytes'
    noise_bytes = 8  # burst length 1..noise_bytes
    [rs485]          # per command frame (controller -> drives)
    noise = 0.0
    noise_bytes = 8
    [outage]         # bench-time windows [t0, t1) in s (0 <= t0 < t1, finite, not overlapping)
    feedback = [[10.0, 10.2]]   # the drives send nothing (their counters keep running)
    vision = []                 # the camera PC sends nothing (its SEQ keeps running)

A CAN frame corrupted on a real wire is destroyed by the controller's CRC check (it is a
lost frame: ``drop``); ``corrupt`` models a malformed frame that does reach the
application (wrong DLC).  Noise bytes never take the values 0xA5 (SCI sync) or 0x01 (the
Modbus slave address), so every noise byte is counted as garbage and nothing else.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from ..config.errors import ConfigError, did_you_mean
from ..config.schema import read_toml

#: Longest noise burst a profile may ask for (bytes). A burst goes before every packet; the 1 Mbaud
#: links carry about 1,800 bytes (11-bit characters) per 20 ms period. noise_bytes = 10**12 built
#: bursts of up to a terabyte in memory: the run hung.
NOISE_BYTES_MAX = 1024

SECTIONS = {
    "can": ("drop", "duplicate", "corrupt", "delay", "delay_s"),
    "sci": ("corrupt", "truncate", "noise", "noise_bytes"),
    "rs485": ("noise", "noise_bytes"),
    "outage": ("feedback", "vision"),
}


@dataclass(frozen=True)
class FaultProfile:
    name: str = "none"
    seed: int = 1
    can_drop: float = 0.0
    can_duplicate: float = 0.0
    can_corrupt: float = 0.0
    can_delay: float = 0.0
    can_delay_s: float = 0.010
    sci_corrupt: float = 0.0
    sci_truncate: float = 0.0
    sci_noise: float = 0.0
    sci_noise_bytes: int = 8
    rs485_noise: float = 0.0
    rs485_noise_bytes: int = 8
    feedback_outages: tuple[tuple[float, float], ...] = ()
    vision_outages: tuple[tuple[float, float], ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {f.name: (list(map(list, getattr(self, f.name))) if f.name.endswith("outages")
                         else getattr(self, f.name)) for f in fields(self)}

    @property
    def active(self) -> bool:
        return self != replace(FaultProfile(), name=self.name, seed=self.seed)

    def windows_after(self, run_s: float) -> list[str]:
        """One line per outage window that starts at or after the run's end (it injects nothing).

        The built-in outages start at 10 s (fig12's and fig9's 20 s and 14 s runs): on a 10 s
        scenario ``--faults all`` silently left them out.
        """
        out = []
        for what, windows in (("feedback", self.feedback_outages), ("vision", self.vision_outages)):
            for t0, t1 in windows:
                if t0 >= run_s - 1e-9:
                    out.append(f"fault profile '{self.name}': its {what} outage [{t0:g}, {t1:g}) s starts at or after "
                               f"the run's end ({run_s:g} s) and injects nothing (a longer --duration, or a profile "
                               "file with an earlier [outage] window)")
        return out


BUILTIN: dict[str, FaultProfile] = {
    "none": FaultProfile("none"),
    "can_drop10_sci_corrupt1": FaultProfile("can_drop10_sci_corrupt1", can_drop=0.10, sci_corrupt=0.01),
    "feedback_outage_200ms": FaultProfile("feedback_outage_200ms", feedback_outages=((10.0, 10.2),)),
    "vision_outage_200ms": FaultProfile("vision_outage_200ms", vision_outages=((10.0, 10.2),)),
    "can_mixed": FaultProfile("can_mixed", can_drop=0.05, can_duplicate=0.05, can_corrupt=0.02, can_delay=0.05),
    "serial_noise": FaultProfile("serial_noise", sci_noise=0.1, sci_truncate=0.02, sci_corrupt=0.02,
                                 rs485_noise=0.05),
    "all": FaultProfile("all", can_drop=0.05, can_duplicate=0.02, can_corrupt=0.02, can_delay=0.02,
                        sci_corrupt=0.01, sci_truncate=0.01, sci_noise=0.05, rs485_noise=0.05,
                        feedback_outages=((10.0, 10.2),), vision_outages=((12.0, 12.1),)),
}


def _is_number(v: Any) -> bool:
    """A TOML integer or float, not a boolean (Python's bool is an int: ``drop = true`` was a probability of 1)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v: Any) -> bool:
    """A number that is a finite float (an integer of 400 digits is not: float() overflows)."""
    try:
        return _is_number(v) and math.isfinite(v)
    except OverflowError:
        return False


def _infinite(v: Any) -> bool:
    try:
        return _is_number(v) and math.isinf(v)
    except OverflowError:
        return False


#: What an ``[outage]`` entry holds, in the words of every message about one.
_WINDOWS_TEXT = "a list of [t0, t1] windows in s, 0 <= t0 < t1, finite"


def _outage_windows(file: str, key: str, value: Any) -> tuple[tuple[float, float], ...]:
    """The windows of one ``[outage]`` entry, in time order; ConfigError for anything else.

    The times are finite: ``[10.0, inf]`` was taken, and the run's metrics.json then held
    ``Infinity``, which is not JSON (an outage to the end of the run is any t1 past its
    duration). Two windows that overlap are refused rather than merged: the profile says two
    things about the same instant (a typo, most likely), and the message gives the union to
    write instead.
    """
    if not isinstance(value, list):
        raise ConfigError(file, key, value, _WINDOWS_TEXT)
    windows = []
    for i, w in enumerate(value):
        ok = (isinstance(w, list) and len(w) == 2 and all(_finite(x) for x in w)
              and 0 <= w[0] < w[1])
        if not ok:
            raise ConfigError(file, f"{key}[{i}]", w, _WINDOWS_TEXT + (" (an outage to the end of the run: any "
                              "t1 past its duration)" if isinstance(w, list) and any(
                                  _infinite(x) for x in w) else ""))
        windows.append((float(w[0]), float(w[1])))
    windows.sort()
    for (a0, a1), (b0, b1) in zip(windows, windows[1:]):
        if b0 < a1:
            raise ConfigError(file, key, f"[{a0:g}, {a1:g}] and [{b0:g}, {b1:g}], which overlap",
                              f"windows that do not overlap (one window [{a0:g}, {max(a1, b1):g}] "
                              "for both)")
    return tuple(windows)


def load_profile(spec: str | None) -> FaultProfile:
    """A built-in name (see :data:`BUILTIN`) or the path of a TOML profile; None: no faults.

    An empty or blank ``--faults ''`` (an unset shell variable, say) is refused rather than taken
    as ``none``: the user asked for a profile and named none."""
    if spec is None:
        return BUILTIN["none"]
    if not spec.strip():
        raise ConfigError("(command line)", "--faults", spec,
                          "a built-in profile (" + ", ".join(BUILTIN) + ") or the path of a TOML profile; "
                          "leave --faults out for no faults")
    if spec in BUILTIN:
        return BUILTIN[spec]
    path = Path(spec)
    if not path.exists():
        looks_like_file = path.suffix == ".toml" or "/" in spec or "\\" in spec
        raise ConfigError("(command line)", "--faults", spec,
                          ("an existing fault profile file (no such file)" if looks_like_file else
                           "a built-in profile (" + ", ".join(BUILTIN) + ") or the path of a TOML profile"
                           + did_you_mean(spec, BUILTIN)))
    data = read_toml(str(path))
    kw: dict[str, Any] = {"name": path.stem}
    for key, val in data.items():
        if key == "seed":
            if isinstance(val, bool) or not isinstance(val, int) or val < 0:  # (as every other seed: 0 or more)
                raise ConfigError(str(path), "seed", val, "an integer, 0 or more")
            kw["seed"] = val
            continue
        if key not in SECTIONS or not isinstance(val, dict):
            shown = f"a table [{key}]" if isinstance(val, dict) else val
            raise ConfigError(str(path), key, shown, "one of seed, [can], [sci], [rs485], [outage] "
                              "(is this a fault profile? docs: README, Bench)")
        for sub, v in val.items():
            if sub not in SECTIONS[key]:
                raise ConfigError(str(path), f"{key}.{sub}", v, "one of " + ", ".join(SECTIONS[key])
                                  + did_you_mean(sub, SECTIONS[key]))
            name = f"{key}.{sub}"
            if key == "outage":
                kw[f"{sub}_outages"] = _outage_windows(str(path), name, v)
            elif sub == "noise_bytes":
                if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= NOISE_BYTES_MAX:
                    raise ConfigError(str(path), name, v, f"an integer 1..{NOISE_BYTES_MAX} (a burst before each "
                                      "packet, within the 20 ms period of a 1 Mbaud link)")
                kw[f"{key}_{sub}"] = v
            elif sub == "delay_s":
                if not _is_number(v) or not 0 < v < 0.02:
                    raise ConfigError(str(path), name, v, "a delay in s, 0 < delay_s < the 0.02 s feedback period")
                kw["can_delay_s"] = float(v)
            else:
                if not _is_number(v) or not 0.0 <= v <= 1.0:
                    raise ConfigError(str(path), name, v, "a probability 0..1")
                kw[f"{key}_{sub}"] = float(v)
    prof = FaultProfile(**kw)
    # each frame / packet gets at most one of these faults: their probabilities share one draw
    for section, keys in (("can", ("drop", "duplicate", "corrupt", "delay")), ("sci", ("corrupt", "truncate"))):
        total = sum(getattr(prof, f"{section}_{k}") for k in keys)
        if total > 1.0 + 1e-12:
            raise ConfigError(str(path), " + ".join(f"{section}.{k}" for k in keys), f"sum {total:g}",
                              "probabilities summing to at most 1 (at most one of them per "
                              f"{'frame' if section == 'can' else 'packet'})")
    return prof


def in_windows(t: float, windows: tuple[tuple[float, float], ...]) -> bool:
    return any(a <= t < b for a, b in windows)


_NOISE_VALUES = bytes(b for b in range(256) if b not in (0xA5, 0x01))


@dataclass
class CanFaultInjector:
    """Decides the fate of each JointState frame; counts what it injected."""

    profile: FaultProfile
    rng: random.Random = field(init=False)
    injected: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        self.rng = random.Random(self.profile.seed * 1000 + 11)
        self.injected = {"can_dropped": 0, "can_duplicated": 0, "can_corrupted": 0, "can_delayed": 0}

    def apply(self, t: float, data: bytes) -> list[tuple[float, bytes]]:
        """[(send time, payload), ...] for one frame planned at ``t``."""
        p = self.profile
        if not (p.can_drop or p.can_duplicate or p.can_corrupt or p.can_delay):
            return [(t, data)]
        u = self.rng.random()
        if u < p.can_drop:
            self.injected["can_dropped"] += 1
            return []
        u -= p.can_drop
        if u < p.can_duplicate:
            self.injected["can_duplicated"] += 1
            return [(t, data), (t, data)]
        u -= p.can_duplicate
        if u < p.can_corrupt:
            self.injected["can_corrupted"] += 1
            return [(t, data[: self.rng.randrange(0, len(data))])]
        u -= p.can_corrupt
        if u < p.can_delay:
            self.injected["can_delayed"] += 1
            return [(t + p.can_delay_s, data)]
        return [(t, data)]


def emulator_injected_keys(name: str) -> tuple[str, ...]:
    """The ``injected_faults`` counters the emulator ``name`` ("plant" or "vision") reports in its statistics
    (whatever its profile: every counter is there, 0 when nothing of its kind was injected)."""
    profile = FaultProfile("none")
    if name == "plant":
        return (*CanFaultInjector(profile).injected, "feedback_outage_samples")
    return (*SerialFaultInjector(profile, "sci").injected, "vision_outage_frames")


@dataclass
class SerialFaultInjector:
    """Noise bursts, truncation and corruption of the packets written on one serial link."""

    profile: FaultProfile
    link: str  # "sci" or "rs485"
    rng: random.Random = field(init=False)
    injected: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        self.rng = random.Random(self.profile.seed * 1000 + (23 if self.link == "sci" else 37))
        k = self.link
        self.injected = {f"{k}_noise_bursts": 0, f"{k}_noise_bytes": 0, f"{k}_corrupted": 0,
                         f"{k}_truncated": 0, f"{k}_damaged_bytes": 0}

    def apply(self, packet: bytes) -> bytes:
        p, k, rng = self.profile, self.link, self.rng
        noise = p.sci_noise if k == "sci" else p.rs485_noise
        corrupt = p.sci_corrupt if k == "sci" else 0.0
        truncate = p.sci_truncate if k == "sci" else 0.0
        if not (noise or corrupt or truncate):
            return packet
        out = b""
        if noise and rng.random() < noise:
            n = rng.randint(1, p.sci_noise_bytes if k == "sci" else p.rs485_noise_bytes)
            out = bytes(rng.choice(_NOISE_VALUES) for _ in range(n))
            self.injected[f"{k}_noise_bursts"] += 1
            self.injected[f"{k}_noise_bytes"] += n
        u = rng.random()
        if u < corrupt:
            b = bytearray(packet)
            i = rng.randrange(3, len(b))
            b[i] ^= rng.randrange(1, 256)
            packet = bytes(b)
            self.injected[f"{k}_corrupted"] += 1
            self.injected[f"{k}_damaged_bytes"] += len(packet)
        elif u < corrupt + truncate:
            packet = packet[: rng.randrange(3, len(packet) - 2)]
            self.injected[f"{k}_truncated"] += 1
            self.injected[f"{k}_damaged_bytes"] += len(packet)
        return out + packet
