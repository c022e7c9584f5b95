"""MAVLink 2 signing keys: `murk keys new FILE` writes one (32 random bytes as 64 hex digits, mode 0600, never
over an existing file); `murk run --signing-key FILE` signs with it; `murk keys install FILE --connect CONN` gives
it to a vehicle by SETUP_SIGNING. A key lives in its own file, never in a mission file (which is copied into every
log)."""

from __future__ import annotations

import os
import secrets
import stat
import time

KEY_BYTES = 32
EPOCH_2015 = 1420070400  # unix s: MAVLink signing's epoch
TICKS_PER_S = 100_000  # signing timestamps are in 10 us


class KeyError_(ValueError):
    """A key file a person got wrong: one line."""


def new_key(path: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)  # FileExistsError: never overwrite a key
    with os.fdopen(fd, "w") as fh:
        fh.write(secrets.token_bytes(KEY_BYTES).hex() + "\n")


def read_key(path: str) -> bytes:
    """The key in a file `new_key` wrote; refused when others may read it (as ssh refuses such a key)."""
    try:
        st = os.stat(path)
        with open(path, encoding="ascii") as fh:
            text = fh.read(256).strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise KeyError_(f"{path}: cannot read the signing key: {exc}") from None
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyError_(f"{path}: the signing key is readable by others (mode {stat.S_IMODE(st.st_mode):o}): "
                        f"chmod 600 {path}")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise KeyError_(f"{path}: a signing key is 64 hex digits (murk keys new writes one)")
    return key


def now_ticks() -> int:
    return int((max(time.time(), EPOCH_2015) - EPOCH_2015) * TICKS_PER_S)


CONFIRM_PARAM = "SYSID_THISMAV"  # read back over the signed link: ArduSub 4.5 and later know this name


def install_key(path: str, connection: str, target_system: int = 1, connect_timeout: float = 10.0) -> None:
    """SETUP_SIGNING with the key in `path` (ArduPilot sends no answer to it), then a parameter read signed with
    the key: its answer, which pymavlink takes only signed with the same key, confirms the install."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from .link import LINK_ID, Link, LinkError

    key = read_key(path)
    link = Link(connection, target_system=target_system, connect_timeout=connect_timeout)
    try:
        link.start(heartbeat_timeout=connect_timeout)
        link.send(mavlink.MAVLink_setup_signing_message(link.target_system, link.target_component, list(key),
                                                        now_ticks()))
        link.conn.setup_signing(key, sign_outgoing=True, link_id=LINK_ID)
        if link.get_param(CONFIRM_PARAM, timeout=1.0, retries=3) is None:
            raise LinkError(f"{connection}: SETUP_SIGNING sent, but no signed answer came back: the vehicle may "
                            "not take SETUP_SIGNING on this link")
    finally:
        link.close()
