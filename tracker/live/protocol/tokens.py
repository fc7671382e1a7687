"""The shared token of a controller that listens beyond loopback: its form, where it is read from, how it is compared.

A token is 16 to 128 characters of ``A-Z a-z 0-9 . _ ~ + / = -`` (so that it fits one protocol field
and a base64 or hex secret fits it). No message of this module, nor of the protocol, ever shows it.
"""

import hmac
import os
import re

from tracker.exceptions import ConfigError

TOKEN_ENV = "TRACKER_CONTROLLER_TOKEN"
TOKEN_MIN_CHARS = 16
TOKEN_MAX_CHARS = 128
TOKEN_CHARACTERS = "A-Z a-z 0-9 . _ ~ + / = -"
MAX_AUTH_FAILURES = 3  # wrong tokens on one connection before the controller closes it
TOKEN_PATTERN = rf"[A-Za-z0-9._~+/=-]{{{TOKEN_MIN_CHARS},{TOKEN_MAX_CHARS}}}"
_TOKEN = re.compile(TOKEN_PATTERN)


def is_token(text):
    """Return True if ``text`` has the form of a token.

    >>> is_token("s3cret-token-0123"), is_token("short"), is_token("with space in it!")
    (True, False, False)
    """
    return _TOKEN.fullmatch(text) is not None


def parse_token(text, where):
    """Return ``text`` if it is a token; ConfigError naming ``where`` (never the text) if not."""
    if not is_token(text):
        problem = (f"{len(text)} characters" if not TOKEN_MIN_CHARS <= len(text) <= TOKEN_MAX_CHARS
                   else "a character outside that set")
        raise ConfigError(f"{where}: a token is {TOKEN_MIN_CHARS} to {TOKEN_MAX_CHARS} characters of "
                          f"{TOKEN_CHARACTERS}; it has {problem}")
    return text


def load_token(token_file=None, environ=None):
    """Return the token of ``token_file`` (its whole text, surrounding whitespace ignored), else of the
    environment variable ``TRACKER_CONTROLLER_TOKEN`` (unset or empty: none), else None.

    ConfigError (one line, naming the file or the variable, never the token) for a file that cannot be
    read or a text that is not a token.
    """
    if token_file is not None:
        try:
            with open(token_file, "rb") as file:
                data = file.read(4 * TOKEN_MAX_CHARS + 1)
        except OSError as exc:
            raise ConfigError(f"{token_file}: cannot read the token file: {exc.strerror or exc}") from None
        try:
            text = data.decode("ascii").strip()
        except UnicodeDecodeError:
            raise ConfigError(f"{token_file}: a token file holds ASCII only") from None
        return parse_token(text, str(token_file))
    environ = os.environ if environ is None else environ
    text = environ.get(TOKEN_ENV, "")
    return parse_token(text, TOKEN_ENV) if text else None


def tokens_equal(given, expected):
    """Return True if the two tokens are equal, in a time that does not depend on where they differ."""
    return hmac.compare_digest(given.encode("ascii"), expected.encode("ascii"))
