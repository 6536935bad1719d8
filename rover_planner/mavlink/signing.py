"""MAVLink 2 message signing: the secret key, from wherever the user keeps it, and links set up to sign.

A key is 32 bytes, given as 64 hex digits (`--signing-key`, a key file, or the environment
variable ROVER_PLANNER_SIGNING_KEY), or as a passphrase hashed with SHA-256 as MAVProxy's
`signing setup` does (`--signing-passphrase`). A key file must not be readable by others
(chmod 600). Keys never appear in logs: `redacted` hides them in a command line.

Signed links accept unsigned HEARTBEAT and RADIO_STATUS only (as ArduPilot does, so a
ground station without the key still sees the vehicle and the radio); everything else
must carry a good signature with a timestamp newer than the last from that sender.

Example:
    >>> passphrase_key("secret").hex()[:16]
    '2bb80d537b1da3e3'
    >>> redacted(["run", "m.yaml", "--signing-key", "00" * 32, "--signing-passphrase=x"])
    ['run', 'm.yaml', '--signing-key', '<hidden>', '--signing-passphrase=<hidden>']
"""

from __future__ import annotations

import argparse
import hashlib
import os
import stat
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import InputError

ENV_KEY = "ROVER_PLANNER_SIGNING_KEY"
SECRET_OPTIONS = ("--signing-key", "--signing-passphrase")
UNSIGNED_ALLOWED = frozenset({mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS})
_EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 us units from 2015-01-01 UTC


def key_from_hex(text: str, source: str) -> bytes:
    """A 32-byte key from 64 hex digits; InputError naming `source` otherwise (never echoing the text)."""
    digits = text.strip()
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        key = b""
    if len(key) != 32:
        raise InputError(source, None, "", f"a signing key is 64 hex digits (got {len(digits)} characters)")
    return key


def passphrase_key(passphrase: str) -> bytes:
    """The key MAVProxy derives from a passphrase: SHA-256 of its ASCII bytes."""
    return hashlib.sha256(passphrase.encode("ascii", errors="strict")).digest()


def key_from_file(path: str | Path) -> bytes:
    """The hex key in a file only its owner may read."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        text = p.read_text()
    except OSError as e:
        raise InputError(str(p), "--signing-key-file", "", e.strerror or str(e)) from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise InputError(str(p), "--signing-key-file", "", f"is readable by others (mode {stat.S_IMODE(mode):o}); "
                         "chmod 600 it")
    return key_from_hex(text, str(p))


def resolve_key(key_hex: str | None = None, passphrase: str | None = None, key_file: str | None = None,
                environ: Mapping[str, str] = os.environ) -> bytes | None:
    """The key the options (first given of: key, passphrase, key file) or the environment name; None: unsigned."""
    if key_hex:
        return key_from_hex(key_hex, "--signing-key")
    if passphrase:
        try:
            return passphrase_key(passphrase)
        except UnicodeEncodeError:
            raise InputError("--signing-passphrase", None, "", "must be ASCII, as MAVProxy hashes it") from None
    if key_file:
        return key_from_file(key_file)
    if environ.get(ENV_KEY):
        return key_from_hex(environ[ENV_KEY], ENV_KEY)
    return None


def signing_timestamp(now: float | None = None) -> int:
    """Now in MAVLink signing time (10 us units since 2015-01-01 UTC)."""
    t = time.time() if now is None else now
    return int((max(t, _EPOCH_2015) - _EPOCH_2015) * 100_000)


def allow_unsigned(_mav: Any, msg_id: int) -> bool:
    """pymavlink's allow_unsigned_callback: only HEARTBEAT and RADIO_STATUS pass without a signature."""
    return msg_id in UNSIGNED_ALLOWED


def sign_connection(conn: Any, key: bytes) -> None:
    """Sign what a pymavlink connection sends; accept only signed frames (but HEARTBEAT, RADIO_STATUS)."""
    conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=allow_unsigned,
                       initial_timestamp=signing_timestamp())


def sysid_list(text: str) -> frozenset[int]:
    """An argparse type: an allow-list of system ids, e.g. "255,245"."""
    try:
        ids = frozenset(int(t) for t in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected system ids like 255,245, not {text!r}") from None
    if not ids or not all(1 <= i <= 255 for i in ids):
        raise argparse.ArgumentTypeError(f"system ids are 1-255, not {text!r}")
    return ids


def signing_options(parser: argparse.ArgumentParser) -> None:
    """The key options every command that opens a link shares."""
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--signing-key", metavar="HEX", help=f"MAVLink 2 signing key, 64 hex digits (or ${ENV_KEY})")
    group.add_argument("--signing-passphrase", metavar="TEXT", help="signing key from a passphrase (as MAVProxy)")
    group.add_argument("--signing-key-file", metavar="PATH", help="a file holding the hex key, mode 600")


def redacted(argv: list[str]) -> list[str]:
    """A command line with the values of the secret options hidden."""
    out: list[str] = []
    hide_next = False
    for arg in argv:
        if hide_next:
            out.append("<hidden>")
            hide_next = False
        elif arg in SECRET_OPTIONS:
            out.append(arg)
            hide_next = True
        elif arg.split("=", 1)[0] in SECRET_OPTIONS and "=" in arg:
            out.append(arg.split("=", 1)[0] + "=<hidden>")
        else:
            out.append(arg)
    return out
