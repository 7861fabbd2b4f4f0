"""Typed errors of the bag layer; each message is one line a CLI can print as is."""


class BagError(Exception):
    """Base of every bag-layer error."""


class BagNotFoundError(BagError):
    """The bag path, its metadata or one of its storage files does not exist."""


class BagFormatError(BagError):
    """The bag is corrupt, truncated, of an unknown storage or inconsistent with its metadata."""


class BagInterruptedError(BagFormatError):
    """The bag was never closed (its recorder was killed, or is still recording)."""


class UnsupportedSerializationError(BagError):
    """A topic is stored in a serialisation other than CDR."""


class TopicNotFoundError(BagError):
    """A requested topic is not in the bag; the message lists the topics that are."""


class TopicTypeError(BagError):
    """A topic holds a message type other than the one required."""


class BagExistsError(BagError):
    """The output bag exists already and overwriting was not requested."""


class BagWriteError(BagError):
    """The bag cannot be written (unwritable path, full disk, closed writer)."""


class ReplayError(BagError):
    """The replay cannot run (bad parameters for the core, no ticks, wrong model)."""


def one_line(err: BaseException) -> str:
    """Return the first line of an exception's message (a KeyError's key quoted)."""
    text = str(err).strip()
    if isinstance(err, KeyError) and err.args:
        text = repr(err.args[0])
    return (text.splitlines()[0] if text else type(err).__name__).rstrip('.')
