"""The CAN link: one name per transport, resolved from options or the environment.

==========  ========================  ====================================================
link        python-can interface      notes
==========  ========================  ====================================================
direct      (none)                    no bus: the ideal-plant simulator path
virtual     ``virtual``               in-process; the default
udp         ``udp_multicast``         separate processes on one host; ALWAYS hop_limit=0
socketcan   ``socketcan``             any channel (vcan0, can0); needs AF_CAN in the kernel
==========  ========================  ====================================================

Resolution order, like python-can: the explicit argument, then ``CAN_INTERFACE`` /
``CAN_CHANNEL`` (python-can interface names are accepted: ``udp_multicast`` means
``udp``), then the default (``virtual``).  udp_multicast's default TTL of 1 would
put frames on the local network; :func:`open_bus` always passes ``hop_limit=0`` and
refuses anything else.  The UDP port isolates concurrent runs (``CAN_UDP_PORT``).
"""

from __future__ import annotations

import ipaddress
import os
import random
from collections.abc import Mapping
from dataclasses import dataclass

import can

LINKS: tuple[str, ...] = ("direct", "virtual", "udp", "socketcan")
DEFAULT_LINK = "virtual"
INTERFACE_OF: dict[str, str] = {"virtual": "virtual", "udp": "udp_multicast", "socketcan": "socketcan"}
_ALIASES: dict[str, str] = {"udp_multicast": "udp", "none": "direct"}
#: python-can's default IPv6 group for udp_multicast (``UdpMulticastBus.DEFAULT_GROUP_IPv6``), so that its
#: tools (``python -m can.logger -i udp_multicast``, can.viewer) hear a run on their default channel
UDP_DEFAULT_GROUP = "ff15:7079:7468:6f6e:6465:6d6f:6d63:6173"
UDP_DEFAULT_PORT = 43113
DEFAULT_CHANNEL: dict[str, str] = {"direct": "", "virtual": "lce-bench", "udp": UDP_DEFAULT_GROUP,
                                   "socketcan": "vcan0"}


class LinkError(RuntimeError):
    """A link cannot be opened here; the message says why and what to do instead."""


@dataclass(frozen=True)
class CanLink:
    """A resolved CAN link: bench link name, python-can channel and (udp) port."""

    link: str
    channel: str
    port: int = UDP_DEFAULT_PORT
    #: the port was chosen (``--udp-port`` / ``$CAN_UDP_PORT``); a bench run replaces only a default
    #: port by a private one, even where the chosen one is the default's number
    port_chosen: bool = False

    @property
    def interface(self) -> str | None:
        return INTERFACE_OF.get(self.link)

    @property
    def in_process_only(self) -> bool:
        """``virtual`` buses exist only inside one process."""
        return self.link == "virtual"

    def log_channel(self) -> str:
        """Channel name written into candump logs."""
        return {"virtual": "vcan0", "udp": "vcan0"}.get(self.link, self.channel or "can0")


def resolve_link(link: str | None = None, channel: str | None = None, port: int | None = None,
                 env: Mapping[str, str] | None = None) -> CanLink:
    """Resolve ``link``/``channel`` from arguments, then the environment, then defaults.

    A bad value is a :class:`LinkError` naming where it came from (``--link``,
    ``$CAN_INTERFACE``, ``--udp-port``, ``$CAN_UDP_PORT``) and the value.
    """
    env = os.environ if env is None else env
    # given but blank (``--link "$LINK"`` with LINK unset) fell through to $CAN_INTERFACE or the default
    for option, value in (("--link", link), ("--channel", channel)):
        if value is not None and not value.strip():
            raise LinkError(f"{option} {value!r}: empty (an unset variable?); give a value or leave {option} out")
    if link:
        given, source = link, "--link"
    elif env.get("CAN_INTERFACE"):
        given, source = env["CAN_INTERFACE"], "$CAN_INTERFACE"
    else:
        given, source = DEFAULT_LINK, "default link"
    name = _ALIASES.get(given, given)
    if name not in LINKS:
        from ..config.errors import did_you_mean

        raise LinkError(f"{source} '{given}': expected one of {', '.join(LINKS)} "
                        f"(python-can names: virtual, udp_multicast, socketcan){did_you_mean(given, [*LINKS, *_ALIASES])}"
                        + (" -- fix or unset it, or pass --link" if source.startswith("$") else ""))
    env_chan = env.get("CAN_CHANNEL", "")
    # (as $CAN_INTERFACE: "" is unset, spaces are a value that names nothing)
    if not channel and env_chan and not env_chan.strip():
        raise LinkError(f"$CAN_CHANNEL {env_chan!r}: blank; give a channel (e.g. vcan0), unset it, or pass --channel")
    chan = channel or env_chan or DEFAULT_CHANNEL[name]
    chosen = True
    if port is not None:
        port = _check_port(port, "--udp-port")
    elif name == "udp" and env.get("CAN_UDP_PORT"):
        port = _check_port(env["CAN_UDP_PORT"], "$CAN_UDP_PORT")
    else:
        port, chosen = UDP_DEFAULT_PORT, False
    return CanLink(name, chan, port, chosen)


def _check_port(value: object, source: str) -> int:
    """``value`` as a UDP port 1..65535, or a LinkError naming ``source``."""
    try:
        port = int(str(value).strip(), 10)
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        hint = " (or unset it: a bench run then picks a private port)" if source.startswith("$") else ""
        raise LinkError(f"{source} '{value}': expected an integer UDP port 1..65535{hint}")
    return port


def private_udp_port() -> int:
    """A random port so that concurrent udp runs on the same host do not hear each other."""
    return random.SystemRandom().randrange(20000, 60000)


_UDP_CHANNEL_HINT = (f"a udp channel is an IP multicast group (default {UDP_DEFAULT_GROUP}): "
                     "fix --channel / $CAN_CHANNEL, or leave both unset")


def _check_udp_group(channel: str) -> None:
    """LinkError unless ``channel`` is an IPv4/IPv6 multicast address (checked before any socket exists)."""
    try:
        addr = ipaddress.ip_address(channel)
    except ValueError:
        raise LinkError(f"udp channel '{channel}': not an IP address; {_UDP_CHANNEL_HINT}") from None
    if not addr.is_multicast:
        raise LinkError(f"udp channel '{channel}': not a multicast address; {_UDP_CHANNEL_HINT}")


def _close_half_made_bus(exc: BaseException) -> None:
    """Shut down the bus whose ``__init__`` raised ``exc`` (found in the traceback's frames).

    python-can's ``BusABC.__del__`` logs "UdpMulticastBus was not properly shut down"
    for such a half-made object when it is collected, a second stderr line after the
    one-line LinkError (``CAN_CHANNEL='ff15::1%nosuchif' lce-bench run fig8 --link udp``).
    """
    tb = exc.__traceback__
    while tb is not None:
        obj = tb.tb_frame.f_locals.get("self")
        if isinstance(obj, can.BusABC):
            try:
                obj.shutdown()  # marks it shut down first, then releases what its __init__ opened
            except Exception:  # (parts its __init__ never made)
                obj._is_shutdown = True
        tb = tb.tb_next


def open_bus(link: CanLink, **kwargs: object) -> can.BusABC:
    """Open the python-can bus of ``link`` (not for ``direct``)."""
    if link.link == "direct":
        raise LinkError("link 'direct' has no bus")
    if link.link == "virtual":
        return can.Bus(interface="virtual", channel=link.channel, receive_own_messages=False, **kwargs)
    if link.link == "udp":
        hop = kwargs.pop("hop_limit", 0)
        if hop != 0:
            raise LinkError(f"udp_multicast with hop_limit={hop}: refused, frames must stay on the host "
                            "(hop_limit=0)")
        _check_udp_group(link.channel)
        try:
            return can.Bus(interface="udp_multicast", channel=link.channel, port=link.port, hop_limit=0,
                           **kwargs)
        except can.CanInterfaceNotImplementedError as exc:
            raise LinkError(f"udp_multicast unavailable: {exc} (pip install msgpack)") from exc
        except (OSError, ValueError, can.CanError) as exc:
            _close_half_made_bus(exc)
            raise LinkError(f"udp channel '{link.channel}' (port {link.port}) cannot be opened here ({exc}); "
                            f"{_UDP_CHANNEL_HINT}") from exc
    try:
        return can.Bus(interface="socketcan", channel=link.channel, **kwargs)
    except (OSError, can.CanError, AttributeError) as exc:
        _close_half_made_bus(exc)
        raise LinkError(
            f"socketcan channel '{link.channel}' cannot be opened here ({exc}); this kernel may have no "
            "AF_CAN: run under tools/vcan-guest (docs/vcan-guest.md)") from exc
