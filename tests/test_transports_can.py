"""CAN link resolution and the buses: virtual, udp_multicast (hop_limit=0 on loopback), socketcan."""

from __future__ import annotations

import socket

import can
import pytest

from lce_ctrl.transports.can_bus import UDP_DEFAULT_GROUP, CanLink, LinkError, open_bus, private_udp_port, resolve_link


def test_resolution_order_like_python_can():
    assert resolve_link(env={}).link == "virtual"
    assert resolve_link(env={"CAN_INTERFACE": "udp_multicast"}).link == "udp"
    assert resolve_link(env={"CAN_INTERFACE": "socketcan", "CAN_CHANNEL": "vcan3"}) == CanLink("socketcan", "vcan3")
    assert resolve_link("direct", env={"CAN_INTERFACE": "udp"}).link == "direct"
    assert resolve_link("socketcan", env={}).channel == "vcan0"
    with pytest.raises(LinkError, match="expected one of"):
        resolve_link("pcan", env={})


def test_udp_defaults_are_python_cans():
    """--channel's help and the code say the default udp channel is python-can's group: it was another
    address, so python-can's tools on their default channel never heard a run."""
    from can.interfaces.udp_multicast import UdpMulticastBus

    from lce_ctrl.transports.can_bus import UDP_DEFAULT_GROUP, UDP_DEFAULT_PORT

    assert UDP_DEFAULT_GROUP == UdpMulticastBus.DEFAULT_GROUP_IPv6
    assert resolve_link(env={"CAN_INTERFACE": "udp_multicast"}).channel == UdpMulticastBus.DEFAULT_GROUP_IPv6
    assert UDP_DEFAULT_PORT == 43113  # UdpMulticastBus's default port


def test_virtual_bus_in_process():
    link = CanLink("virtual", "test-virtual-1")
    a, b = open_bus(link), open_bus(link)
    try:
        a.send(can.Message(arbitration_id=0x101, data=bytes(range(8)), is_extended_id=False))
        m = b.recv(1.0)
        assert m is not None and m.arbitration_id == 0x101 and bytes(m.data) == bytes(range(8))
        assert a.recv(0.0) is None  # no own messages
    finally:
        a.shutdown()
        b.shutdown()


def test_udp_multicast_always_hop_limit_zero():
    link = CanLink("udp", UDP_DEFAULT_GROUP, private_udp_port())
    with pytest.raises(LinkError, match="hop_limit"):
        open_bus(link, hop_limit=1)
    a, b = open_bus(link), open_bus(link)
    try:
        sock = a._multicast._socket  # python-can internals: check the option really is 0
        assert sock.getsockopt(socket.IPPROTO_IPV6, socket.IPV6_MULTICAST_HOPS) == 0
        a.send(can.Message(arbitration_id=0x102, data=b"\x01\x02", is_extended_id=False))
        m = b.recv(2.0)
        assert m is not None and m.arbitration_id == 0x102 and bytes(m.data) == b"\x01\x02"
    finally:
        a.shutdown()
        b.shutdown()


def test_socketcan_reports_how_to_run_it():
    if hasattr(socket, "AF_CAN"):
        try:
            s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
            s.close()
            pytest.skip("this kernel has AF_CAN: covered by the vcan guest run")
        except OSError:
            pass
    with pytest.raises(LinkError, match="vcan-guest"):
        open_bus(CanLink("socketcan", "vcan0"))


@pytest.mark.parametrize("channel,why", [("can0", "not an IP address"), ("1.2.3.4", "not a multicast address"),
                                         ("", "not an IP address")])
def test_a_udp_channel_that_is_no_multicast_group_is_a_link_error(channel, why):
    with pytest.raises(LinkError, match=why) as e:
        open_bus(CanLink("udp", channel, private_udp_port()))
    assert f"udp channel '{channel}'" in str(e.value) and "$CAN_CHANNEL" in str(e.value)


def test_bad_environment_values_are_named():
    with pytest.raises(LinkError, match=r"\$CAN_INTERFACE 'pcan': expected one of"):
        resolve_link(env={"CAN_INTERFACE": "pcan"})
    for bad in ("abc", "0", "65536", "-1", "4.5"):
        with pytest.raises(LinkError, match=rf"\$CAN_UDP_PORT '{bad}': expected an integer UDP port 1..65535"):
            resolve_link("udp", env={"CAN_UDP_PORT": bad})
    assert resolve_link("udp", env={"CAN_UDP_PORT": "47112"}).port == 47112
    assert resolve_link("virtual", env={"CAN_UDP_PORT": "abc"}).link == "virtual"  # only udp uses it
    with pytest.raises(LinkError, match="--udp-port '70000'"):
        resolve_link("udp", port=70000, env={})


def test_a_chosen_udp_port_is_kept_even_if_it_is_python_cans_default():
    """README: a private port per run unless $CAN_UDP_PORT sets one. Setting python-can's own 43113 (so that
    its logger hears the run) was taken for 'not set' and replaced by a random port."""
    from lce_ctrl.bench.run import run_link

    assert run_link(resolve_link("udp", env={"CAN_UDP_PORT": "43113"})).port == 43113
    assert run_link(resolve_link("udp", env={"CAN_UDP_PORT": "47112"})).port == 47112
    assert run_link(resolve_link("udp", port=43113, env={})).port == 43113
    unset = run_link(resolve_link("udp", env={}))
    assert unset.port != 43113 and 20000 <= unset.port < 60000  # not chosen: private
    fixed = CanLink("udp", "ff15::1", 47000)  # a link built with a port (tests, tools) keeps it
    assert run_link(fixed) == fixed


# -- review-proto: edges the tests above left open (mutation review) ----------------------------------


def test_an_explicit_hop_limit_of_zero_is_accepted():
    """hop_limit=0 given by the caller is what open_bus passes anyway (not a duplicate keyword)."""
    bus = open_bus(CanLink("udp", UDP_DEFAULT_GROUP, private_udp_port()), hop_limit=0)
    try:
        assert bus._multicast._socket.getsockopt(socket.IPPROTO_IPV6, socket.IPV6_MULTICAST_HOPS) == 0
    finally:
        bus.shutdown()


def test_the_direct_link_has_no_bus():
    with pytest.raises(LinkError, match="link 'direct' has no bus"):
        open_bus(CanLink("direct", ""))


def test_a_blank_can_channel_is_refused_as_a_blank_can_interface_is():
    """CAN_CHANNEL="   " ran on a channel named by spaces (metrics.json: "channel": "   "), while the same in
    CAN_INTERFACE or --channel was refused; "" stays unset, and --channel still wins over it."""
    with pytest.raises(LinkError, match=r"\$CAN_CHANNEL '   ': blank"):
        resolve_link("virtual", env={"CAN_CHANNEL": "   "})
    with pytest.raises(LinkError, match=r"\$CAN_INTERFACE '  '"):
        resolve_link(env={"CAN_INTERFACE": "  "})
    assert resolve_link("virtual", env={"CAN_CHANNEL": ""}).channel == resolve_link("virtual", env={}).channel
    assert resolve_link("virtual", "bench-y", env={"CAN_CHANNEL": "   "}).channel == "bench-y"


def test_an_explicit_channel_wins_over_the_environment():
    assert resolve_link("socketcan", "vcan7", env={"CAN_CHANNEL": "vcan3"}).channel == "vcan7"
    assert resolve_link("virtual", env={"CAN_CHANNEL": "bench-x"}).channel == "bench-x"
    assert resolve_link("udp", env={}).channel == UDP_DEFAULT_GROUP
    assert resolve_link("none", env={}) == CanLink("direct", "")


def test_log_channel_names():
    """candump logs of the python-can buses say vcan0; a SocketCAN run keeps its own channel name."""
    assert CanLink("virtual", "lce-bench").log_channel() == "vcan0"
    assert CanLink("udp", UDP_DEFAULT_GROUP).log_channel() == "vcan0"
    assert CanLink("socketcan", "can1").log_channel() == "can1"
    assert CanLink("socketcan", "").log_channel() == "can0"
