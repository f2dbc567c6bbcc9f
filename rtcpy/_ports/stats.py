"""The counters of one connector: every datum written is accounted for, nothing is lost silently.

    written = sent-or-stored fates + what is still on its way:
    written = read + superseded + overwritten + skipped + dropped + timeouts + send_failed + closed_lost
              + pending (publisher queue) + blocked (waiting for room) + buffered

- `skipped`: the publisher passed it over by its policy (subscription new, push_policy new / skip, or its
  queue overflowed);
- `overwritten` / `dropped` / `timeouts`: the buffer was full (full_policy overwrite / do_nothing / block);
- `superseded`: a `read_newest` took a newer datum and passed this one over;
- `send_failed`: a remote peer refused it or could not be reached (remote transports);
- `closed_lost`: still buffered, queued or waiting when the connector closed.
- `backlog_overwritten`: at the InPort half of a remote connector (corba_cdr), dropped before the buffer, by
  overwrite, as a put found the backlog of data on their way to the loop full (never `delivered`: there
  ``delivered = read + superseded + overwritten + buffered`` holds);
- `refused` (not a datum's fate here): a put from a writer in another process refused before the buffer
  (a body that does not decode, or one too large).
One half of a connector that crosses processes counts only its own side.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["ConnectorStats"]


@dataclass
class ConnectorStats:
    written: int = 0
    delivered: int = 0  # stored in the reader's buffer
    read: int = 0
    superseded: int = 0
    overwritten: int = 0
    dropped: int = 0
    timeouts: int = 0
    skipped: int = 0
    send_failed: int = 0
    closed_lost: int = 0
    read_empty: int = 0  # read() found nothing new (not a datum's fate)
    refused: int = 0  # a remote put refused before the buffer (not a datum's fate here)
    backlog_overwritten: int = 0  # a remote put's datum dropped before the buffer (corba_cdr backlog full)

    def as_dict(self) -> dict[str, int]:
        return asdict(self)
