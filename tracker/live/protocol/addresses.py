"""Controller addresses: ``HOST``, ``HOST:PORT`` or ``[IPv6]:PORT`` both ways, and whether one is loopback only."""

import ipaddress
import re

from tracker.exceptions import ConfigError
from tracker.live.protocol.grammar import DEFAULT_PORT


def parse_address(text, default_port=DEFAULT_PORT):
    """Return ``(host, port)`` of ``HOST``, ``HOST:PORT`` or ``[IPv6]:PORT``; ConfigError if malformed.

    >>> parse_address("127.0.0.1:5151"), parse_address("[::1]:0"), parse_address("ctl")
    (('127.0.0.1', 5151), ('::1', 0), ('ctl', 5151))
    """
    match = re.fullmatch(r"\[([0-9A-Fa-f:.]+)\](?::([0-9]{1,5}))?|([^\s:\[\]]+)(?::([0-9]{1,5}))?", text)
    if match is None:
        raise ConfigError(f"address: expected HOST, HOST:PORT or [IPV6]:PORT, got {text!r}")
    host = match.group(1) or match.group(3)
    port = match.group(2) or match.group(4)
    port = default_port if port is None else int(port)
    if not 0 <= port <= 65535:
        raise ConfigError(f"address: port must be 0..65535, got {port}")
    return host, port


def format_address(host, port):
    """Return ``HOST:PORT`` (``[HOST]:PORT`` for IPv6), the inverse of :func:`parse_address`."""
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def is_loopback(ip):
    """Return True if the numeric address ``ip`` (a socket's, e.g. ``getsockname()[0]``) is loopback only.

    ``0.0.0.0`` and ``::`` (every interface) are not; an IPv4-mapped IPv6 address is judged as IPv4.

    >>> is_loopback("127.0.0.1"), is_loopback("::1"), is_loopback("::ffff:127.0.0.2"), is_loopback("0.0.0.0")
    (True, True, True, False)
    """
    address = ipaddress.ip_address(ip.split("%", 1)[0])  # a scope (fe80::1%eth0) is not part of the address
    mapped = getattr(address, "ipv4_mapped", None)
    return (mapped or address).is_loopback
