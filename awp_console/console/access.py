"""Who may open the console's websocket, and the operator PIN, as pure logic with explicit time.

Origin (the browser attack: a hostile page open in the operator's browser opens a websocket to
the console): a handshake that carries an ``Origin`` is accepted only if that origin is the
console's own (scheme ``http``, the bound host, the served port; for a loopback host the
loopback names 127.0.0.1, localhost and [::1] are one host; for a wildcard bind 0.0.0.0/:: the
machine's own names and addresses) or one named with ``--allow-origin``. ``Origin: null``
(sandboxed frames, file:// pages) is refused. A handshake *without* an Origin comes from a
non-browser tool (browsers always send one on a websocket handshake); such a tool could forge any
Origin, so refusing it would protect nothing: it is accepted (on the state endpoints and on
viser's socket alike: the bench's bare watcher clients rely on it), and control still needs the
loopback bind or the PIN.

PIN: compared in constant time on UTF-8 bytes; only printable ASCII up to :data:`PIN_MAX_CHARS`
is ever compared (anything else is a clear refusal that still counts as a failure). Per client
address: after each failure the next attempt waits ``backoff_s * 2**(failures-1)`` (capped); a try
inside that wait is not compared and counts as a failure; after ``max_failures`` the address is
locked out for ``lockout_s`` (one address: a shared NAT shares the lockout). Every failure is
logged with the address.
"""

from __future__ import annotations

import hmac
import ipaddress
import logging
import math
import os
import socket
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from awp_console.errors import InputError

log = logging.getLogger("awp_console.console.access")

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
WILDCARD_HOSTS = ("0.0.0.0", "::", "")
PIN_MIN_CHARS = 4
PIN_MAX_CHARS = 64
PIN_ENV = "AWP_OPERATOR_PIN"
ARGV_PIN_WARNING = (
    "awp-console serve: WARNING: --operator-pin on the command line is deprecated and insecure: "
    "every user of this computer sees it in the process list (ps). Use --operator-pin-file PATH "
    f"or the {PIN_ENV} environment variable."
)


# -- Origin -----------------------------------------------------------------------------------
def normalise_origin(text: str) -> str | None:
    """``scheme://host:port`` in lower case (default port made explicit), or None if ``text`` is
    not an http(s) origin (``null``, garbage, a path or credentials in it)."""
    if not isinstance(text, str) or len(text) > 300:
        return None
    try:
        parts = urlsplit(text.strip())
        port = parts.port
    except ValueError:
        return None
    if parts.scheme not in ("http", "https") or not parts.hostname or parts.username or parts.password:
        return None
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        return None
    port = port or (443 if parts.scheme == "https" else 80)
    return _origin(parts.scheme, parts.hostname, port)


def _origin(scheme: str, host: str, port: int) -> str:
    host = host.lower().strip("[]")
    return f"{scheme}://{'[' + host + ']' if ':' in host else host}:{port}"


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def own_hosts(host: str) -> set[str]:
    """Host names a browser may use to reach a console bound to ``host``."""
    host = host.lower().strip("[]")
    names = {host}
    if _is_loopback(host):
        names.update(LOOPBACK_NAMES)
    elif host in WILDCARD_HOSTS:
        names.update(LOOPBACK_NAMES)
        for name in {socket.gethostname(), socket.getfqdn()}:
            names.add(name.lower())
            try:
                names.update(str(ai[4][0]).lower() for ai in socket.getaddrinfo(name, None))
            except OSError:
                pass
        names.discard("")
    return names


@dataclass(frozen=True)
class OriginPolicy:
    allowed: frozenset[str]

    @classmethod
    def for_console(cls, host: str, port: int, extra: tuple[str, ...] = ()) -> OriginPolicy:
        allowed = {_origin("http", h, port) for h in own_hosts(host)}
        for text in extra:
            o = normalise_origin(text)
            if o is None:
                raise InputError(f"--allow-origin {text!r}: expected an origin like http://host:port")
            allowed.add(o)
        return cls(frozenset(allowed))

    def check(self, origin: str | None) -> tuple[bool, str]:
        """(accepted, why). ``origin`` None: no Origin header (a non-browser tool)."""
        if origin is None:
            return True, "no Origin (non-browser client)"
        o = normalise_origin(origin)
        if o is None:
            return False, f"Origin {origin[:80]!r} is not an http(s) origin"
        if o in self.allowed:
            return True, "own origin"
        return False, f"Origin {o} is not this console's (allow it with --allow-origin {o})"


# -- PIN --------------------------------------------------------------------------------------
def check_pin_text(pin: object, where: str) -> str:
    """A configured PIN: printable ASCII, PIN_MIN_CHARS..PIN_MAX_CHARS, no blanks."""
    if not isinstance(pin, str):
        raise InputError(f"{where}: the PIN must be text")
    pin = pin.strip()
    if not (PIN_MIN_CHARS <= len(pin) <= PIN_MAX_CHARS) or not all(33 <= ord(ch) < 127 for ch in pin):
        raise InputError(
            f"{where}: the PIN must be {PIN_MIN_CHARS}..{PIN_MAX_CHARS} printable ASCII characters without blanks"
        )
    return pin


def load_pin(pin_file: str | None, argv_pin: str | None, environ=os.environ) -> tuple[str | None, list[str]]:
    """The operator PIN from ``--operator-pin-file``, else ``AWP_OPERATOR_PIN``, else the
    deprecated ``--operator-pin``. Returns (pin or None, warnings to print)."""
    warnings = []
    sources = [
        s
        for s, v in (("--operator-pin-file", pin_file), (PIN_ENV, environ.get(PIN_ENV)), ("--operator-pin", argv_pin))
        if v
    ]
    if len(sources) > 1:
        raise InputError(f"the operator PIN is given twice ({' and '.join(sources)}): give it once")
    if pin_file:
        try:
            with open(pin_file, "rb") as f:
                raw = f.read(PIN_MAX_CHARS + 64)
        except OSError as e:
            raise InputError(f"--operator-pin-file {pin_file}: {e.strerror}") from None
        try:
            text = raw.decode("ascii")
        except UnicodeDecodeError:
            raise InputError(f"--operator-pin-file {pin_file}: the PIN must be printable ASCII") from None
        return check_pin_text(text, f"--operator-pin-file {pin_file}"), warnings
    if environ.get(PIN_ENV):
        return check_pin_text(environ[PIN_ENV], PIN_ENV), warnings
    if argv_pin:
        warnings.append(ARGV_PIN_WARNING)
        return check_pin_text(argv_pin, "--operator-pin"), warnings
    return None, warnings


@dataclass
class _Record:
    failures: int = 0
    next_ok_s: float = -math.inf
    locked_until_s: float = -math.inf


@dataclass
class PinGate:
    """Constant-time PIN check with per-address back-off and lockout (explicit time)."""

    pin: str
    max_failures: int = 5
    backoff_s: float = 1.0
    backoff_max_s: float = 30.0
    lockout_s: float = 300.0
    compares: int = 0  # PINs actually compared (for tests and the log)
    _records: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._pin_bytes = check_pin_text(self.pin, "operator PIN").encode("ascii")

    def attempt(self, address: str, text: object, t_s: float) -> tuple[bool, str]:
        """(accepted, one line for the client). Logs every refusal with the address."""
        rec = self._records.setdefault(address, _Record())
        if t_s < rec.locked_until_s:
            msg = f"locked out after {rec.failures} wrong PINs: try again in {math.ceil(rec.locked_until_s - t_s)} s"
            log.warning("PIN attempt from %s refused: %s", address, msg)
            return False, msg
        if t_s < rec.next_ok_s:
            problem = f"a try inside the back-off ({rec.next_ok_s - t_s:.1f} s left) is not compared"
        else:
            problem = _pin_problem(text)
            if problem is None:
                self.compares += 1
                if hmac.compare_digest(text.encode("ascii"), self._pin_bytes):
                    self._records.pop(address, None)
                    return True, "PIN accepted"
                problem = "wrong PIN"
        rec.failures += 1  # a try inside the back-off counts too: hammering ends in the lockout
        if rec.failures >= self.max_failures:
            rec.locked_until_s = t_s + self.lockout_s
            msg = f"{problem}; locked out for {self.lockout_s:.0f} s after {rec.failures} failures"
        else:
            wait = min(self.backoff_max_s, self.backoff_s * 2 ** (rec.failures - 1))
            rec.next_ok_s = t_s + wait
            msg = f"{problem}; next try in {wait:.0f} s"
        log.warning("PIN failure %d from %s: %s", rec.failures, address, msg)
        return False, msg

    def locked(self, address: str, t_s: float) -> bool:
        rec = self._records.get(address)
        return rec is not None and t_s < rec.locked_until_s


def _pin_problem(text: object) -> str | None:
    if not isinstance(text, str):
        return "the PIN must be text"
    if len(text) > PIN_MAX_CHARS:
        return f"the PIN has at most {PIN_MAX_CHARS} characters"
    if not all(33 <= ord(ch) < 127 for ch in text):
        return "the PIN has only ASCII letters, digits and signs (no blanks, no accents)"
    return None
