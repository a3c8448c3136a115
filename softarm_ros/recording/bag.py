"""
Write and read rosbag2 bags in MCAP storage, as ``ros2 bag record -s mcap`` lays them out.

Layout of a bag directory ``BAG_DIR``::

    BAG_DIR/
      metadata.yaml          rosbag2 v9: files, topics (type, QoS, count), start, duration
      BAG_DIR_0.mcap         profile "ros2": one schema per type (encoding ros2msg, the .msg
                             text), one channel per topic (message encoding cdr, channel
                             metadata offered_qos_profiles + topic_type_hash), messages as
                             the CDR bytes the middleware carried, log and publish time = the
                             receive time [ns since the Unix epoch]; zstd-compressed chunks,
                             message indexes and a summary; metadata records "rosbag2"
                             (ROS_DISTRO, serialized_metadata) and "softarm_ros" (package
                             version, profile path and text, node parameters)

:class:`BagWriter` streams: messages go into the current chunk, which is compressed and
written once it holds ``CHUNK_SIZE`` bytes, so memory stays bounded whatever the length of
the recording. :meth:`BagWriter.close` writes the summary, the indexes and ``metadata.yaml``;
until then the MCAP file is readable only by a scanning reader. :class:`BagReader` reads a
bag back (no ROS needed: messages are decoded from the schemas stored in the file).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import threading
import time
from typing import Any, Iterator, Mapping, Sequence

from softarm_ros.recording import metadata as bagmeta
from softarm_ros.recording.msgdefs import ENCODING, full_text

CHUNK_SIZE = 1024 * 1024  # bytes of messages per compressed chunk
SOFTARM_METADATA = 'softarm_ros'  # name of the MCAP metadata record with our own keys


def mcap_name(bag_dir: str | os.PathLike) -> str:
    """
    Return the storage file's name in a bag directory.

    ``<dir name>_0.mcap`` (rosbag2's rule).
    """
    return f'{Path(bag_dir).resolve().name}_0.mcap'


@dataclass
class _Topic:
    info: bagmeta.TopicInfo
    channel_id: int
    first_ns: int = 0
    last_ns: int = 0


class BagWriter:
    """
    A rosbag2 bag directory being written; thread-safe.

    ``bag_dir`` must not exist or be empty (as with ``ros2 bag record -o``).
    ``custom_data`` (str → str) goes into ``metadata.yaml``'s ``custom_data``; ``softarm``
    (str → str) into the MCAP metadata record ``softarm_ros``.
    """

    def __init__(self, bag_dir: str | os.PathLike, custom_data: Mapping[str, str] | None = None,
                 softarm: Mapping[str, str] | None = None, compression: str = 'zstd') -> None:
        from mcap.writer import CompressionType, Writer
        from softarm_ros import __version__

        self.path = Path(bag_dir)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise ValueError(f'{self.path}: exists and is not an empty directory; choose a new '
                             'bag directory')
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = mcap_name(self.path)
        self.mcap_path = self.path / self.file_name
        self.custom_data = {'softarm_ros.version': __version__, **dict(custom_data or {})}
        kinds = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 'none': CompressionType.NONE}
        if compression not in kinds:
            raise ValueError(f'compression must be one of {sorted(kinds)}')
        self._stream = open(self.mcap_path, 'wb')  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._stream, chunk_size=CHUNK_SIZE,
                              compression=kinds[compression])
        self._writer.start(profile='ros2', library=f'softarm_ros {__version__} (python mcap)')
        self._writer.add_metadata(SOFTARM_METADATA, {
            'version': __version__, **{k: str(v) for k, v in (softarm or {}).items()}})
        self._lock = threading.Lock()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._closed = False
        self.started = time.time_ns()

    # --- writing -------------------------------------------------------------------------------

    def add_topic(self, name: str, type_name: str, offered_qos: Sequence[Mapping] = (),
                  type_hash: str = '') -> None:
        """Declare a topic (its schema is written once per type). A second call is a no-op."""
        with self._lock:
            if name in self._topics or self._closed:
                return
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    type_name, ENCODING, full_text(type_name).encode())
                self._schemas[type_name] = schema_id
            qos = [dict(q) for q in offered_qos]
            channel_id = self._writer.register_channel(
                topic=name, message_encoding=bagmeta.SERIALIZATION, schema_id=schema_id,
                metadata={'offered_qos_profiles': bagmeta.qos_yaml(qos),
                          'topic_type_hash': type_hash})
            self._topics[name] = _Topic(bagmeta.TopicInfo(name, type_name, qos, type_hash),
                                        channel_id)

    def write(self, topic: str, data: bytes, log_time_ns: int | None = None) -> None:
        """
        Append one serialized (CDR) message of a declared topic.

        The message is stamped ``log_time_ns`` [ns since the Unix epoch; default: now].
        """
        stamp = time.time_ns() if log_time_ns is None else int(log_time_ns)
        with self._lock:
            if self._closed:
                return
            entry = self._topics[topic]
            self._writer.add_message(channel_id=entry.channel_id, log_time=stamp,
                                     publish_time=stamp, data=data,
                                     sequence=entry.info.message_count)
            if entry.info.message_count == 0:
                entry.first_ns = stamp
            entry.info.message_count += 1
            entry.last_ns = stamp

    def message_count(self, topic: str) -> int:
        """Messages written so far on ``topic`` (0 for a topic not declared yet)."""
        with self._lock:
            entry = self._topics.get(topic)
            return 0 if entry is None else entry.info.message_count

    @property
    def topics(self) -> dict[str, bagmeta.TopicInfo]:
        with self._lock:
            return {name: entry.info for name, entry in self._topics.items()}

    def close(self) -> 'BagSummary':
        """Finish the file (summary, indexes), write ``metadata.yaml``; returns the summary."""
        with self._lock:
            if self._closed:
                return self._summary
            self._closed = True
            used = [t for t in self._topics.values() if t.info.message_count]
            start = min((t.first_ns for t in used), default=0)
            end = max((t.last_ns for t in used), default=0)
            info = bagmeta.bag_metadata([t.info for t in self._topics.values()],
                                        self.file_name, start, end, self.custom_data)
            text = bagmeta.dump(info)
            self._writer.add_metadata('rosbag2', {
                'ROS_DISTRO': bagmeta.ROS_DISTRO,
                'serialized_metadata': bagmeta.dump(info, top_level=False)})
            self._writer.finish()
            self._stream.close()
            tmp = self.path / 'metadata.yaml.tmp'
            tmp.write_text(text, encoding='utf-8')
            tmp.replace(self.path / 'metadata.yaml')
            self._summary = BagSummary(
                path=str(self.path), counts={t.info.name: t.info.message_count
                                             for t in self._topics.values()},
                duration=(end - start) * 1e-9, size=self.mcap_path.stat().st_size)
            return self._summary


@dataclass(frozen=True)
class BagSummary:
    """What a recording holds: messages per topic, duration [s] and file size [bytes]."""

    path: str
    counts: dict
    duration: float
    size: int

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def line(self) -> str:
        """One line: total, duration, size, then messages per topic."""
        per_topic = ', '.join(f'{name} {count}' for name, count in sorted(self.counts.items()))
        return (f'recorded {self.path}: {self.messages} messages in {self.duration:.1f} s, '
                f'{self.size / 1e6:.2f} MB ({per_topic or "no topics"})')


# --- reading -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class BagMessage:
    """One message read back: topic, ROS type, log time [ns], CDR bytes, decoded (or None)."""

    topic: str
    type: str  # noqa: A003 (the ROS type: the name rosbag2 and the readers give it)
    log_time: int
    data: bytes
    decoded: Any = None

    @property
    def time(self) -> float:
        """Log time [s since the Unix epoch]."""
        return self.log_time * 1e-9


class BagReader:
    """A rosbag2 MCAP bag directory (or a bare ``.mcap`` file) opened for reading."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            meta = self.path / 'metadata.yaml'
            if not meta.is_file():
                raise ValueError(f'{self.path}: no metadata.yaml (not a rosbag2 bag directory)')
            self.metadata = bagmeta.load(meta)
            if self.metadata.get('storage_identifier') != bagmeta.STORAGE:
                raise ValueError(f'{self.path}: storage '
                                 f'"{self.metadata.get("storage_identifier")}" is not mcap')
            files = self.metadata.get('relative_file_paths') or []
            if len(files) != 1:
                raise ValueError(f'{self.path}: expected one storage file, found {files}')
            self.mcap_path = self.path / files[0]
        elif self.path.suffix == '.mcap' and self.path.is_file():
            self.mcap_path, self.metadata = self.path, {}
        else:
            raise ValueError(f'{self.path}: not a bag directory or .mcap file')
        if not self.mcap_path.is_file():
            raise ValueError(f'{self.mcap_path}: missing')

    def _reader(self, stream, decode: bool = False):
        from mcap.reader import make_reader

        if decode:
            from mcap_ros2.decoder import DecoderFactory

            return make_reader(stream, decoder_factories=[DecoderFactory()])
        return make_reader(stream)

    def topics(self) -> dict[str, str]:
        """Topic → ROS type, from the file's summary."""
        with open(self.mcap_path, 'rb') as stream:
            summary = self._reader(stream).get_summary()
        if summary is None:
            raise ValueError(f'{self.mcap_path}: no summary (the recording was not closed)')
        return {ch.topic: summary.schemas[ch.schema_id].name
                for ch in summary.channels.values()}

    @property
    def start_ns(self) -> int:
        """
        Log time [ns since the Unix epoch] of the bag's first message, of any topic.

        From the file's summary statistics (the rosbag2 ``starting_time``); times "since the
        bag's start" count from it, whichever topics a reader then picks.
        """
        with open(self.mcap_path, 'rb') as stream:
            summary = self._reader(stream).get_summary()
        if summary is None or summary.statistics is None:
            raise ValueError(f'{self.mcap_path}: no summary statistics (the recording was not '
                             'closed)')
        return int(summary.statistics.message_start_time)

    def softarm_metadata(self) -> dict[str, str]:
        """Return the ``softarm_ros`` metadata record (package version, profile, parameters)."""
        with open(self.mcap_path, 'rb') as stream:
            for record in self._reader(stream).iter_metadata():
                if record.name == SOFTARM_METADATA:
                    return dict(record.metadata)
        return {}

    def messages(self, topics: Sequence[str] | None = None, decode: bool = False
                 ) -> Iterator[BagMessage]:
        """Messages in log-time order, optionally of some topics only, optionally decoded."""
        with open(self.mcap_path, 'rb') as stream:
            reader = self._reader(stream, decode)
            if decode:
                for schema, channel, message, decoded in reader.iter_decoded_messages(
                        topics=topics, log_time_order=True):
                    yield BagMessage(channel.topic, schema.name, message.log_time,
                                     message.data, decoded)
            else:
                for schema, channel, message in reader.iter_messages(
                        topics=topics, log_time_order=True):
                    yield BagMessage(channel.topic, schema.name if schema else '',
                                     message.log_time, message.data)

    def find_topic(self, suffix: str) -> str:
        """
        Return the one recorded topic named ``suffix`` or ending in ``/suffix``.

        The one recorded topic named ``suffix`` or ending in ``/suffix`` (e.g. ``pressure`` →
        ``/softarm/pressure``).
        """
        names = sorted(self.topics())
        exact = [n for n in names if n == suffix]
        if exact:
            return exact[0]
        matches = [n for n in names if n.endswith('/' + suffix.lstrip('/'))]
        if len(matches) != 1:
            raise ValueError(f'{self.path}: {"no" if not matches else "several"} recorded '
                             f'topic(s) named {suffix!r} ({matches or names})')
        return matches[0]
