"""Exceptions of the bag package: one family, so callers catch ``BagError`` and nothing else.

Every message names the bag (and, where it matters, the topic and sample) and says what a
user can do about it, because a traceback from inside an MCAP or YAML parser does not.
"""

from __future__ import annotations


class BagError(Exception):
    """Base of every error the bag package raises."""


class WriterError(BagError):
    """A bag cannot be created or written (existing output, unknown type, closed writer)."""


class ReaderError(BagError):
    """A bag cannot be read as asked (missing files, unknown topic, wrong type)."""


class CorruptBagError(ReaderError):
    """The bag's bytes are damaged: bad magic, bad checksum, undecodable records."""


class TruncatedBagError(CorruptBagError):
    """The MCAP file ends early, typically because the recorder was killed.

    ``diesel-ros bag recover BAG`` rebuilds a readable bag from the complete chunks.
    """


class SampleError(ReaderError):
    """A topic's messages do not lie on the sample grid: a sample is missing or duplicated.

    ``topic`` and ``sample`` (the grid index k of time k*Ts) say where.
    """

    def __init__(self, message: str, *, bag: str, topic: str, sample: int) -> None:
        super().__init__(message)
        self.bag = bag
        self.topic = topic
        self.sample = sample
