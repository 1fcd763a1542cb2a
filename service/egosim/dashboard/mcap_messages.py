"""Reading a job's streams.mcap for the dashboard's views: messages as plain Python data, whatever the channel's
encoding. JSON channels (what jobs wrote first) are parsed; protobuf channels (Foxglove's typed messages) are
decoded with the descriptors the file embeds, through `mcap-protobuf-support`'s decoder factory, into the same
shape as Foxglove's JSON encoding of that schema (snake_case fields, `{sec, nsec}` times, `bytes` as bytes).
Without that package a protobuf channel is refused with a message naming it.

Reads go through the file's index (`mcap.reader`), so one frame's messages cost a seek, not a scan."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from mcap.reader import make_reader

_TIME_TYPES = {"google.protobuf.Timestamp", "google.protobuf.Duration"}


class StreamsUnreadable(ValueError):
    """The file, or one of its channels, cannot be decoded here."""


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    encoding: str
    schema: str
    messages: int


def channels(path: str | os.PathLike[str]) -> dict[str, ChannelInfo]:
    """Topic → encoding, schema name and message count, from the file's summary."""
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    if summary is None:
        raise StreamsUnreadable("streams.mcap has no summary section (was the job's file cut short?)")
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        out[ch.topic] = ChannelInfo(ch.topic, ch.message_encoding, schema.name if schema else "", int(counts.get(cid, 0)))
    return out


def messages(path: str | os.PathLike[str], topics: Sequence[str], start_ns: int | None = None,
             stop_ns: int | None = None, in_time_order: bool = True) -> Iterator[tuple[str, int, dict[str, Any]]]:
    """(topic, log time ns, message as plain data) for `topics`, log times in [start_ns, stop_ns), in log-time
    order, or in the file's order with `in_time_order=False` (the reader's merge of chunks by log time costs
    more than decoding the messages; a writer's messages on one topic are in time order either way)."""
    decoders: dict[int, Any] = {}
    window: dict[str, int] = {}
    if start_ns is not None:
        window["starting_at"] = int(start_ns)
    if stop_ns is not None:
        window["ending_before"] = int(stop_ns)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(topics=list(topics), log_time_order=in_time_order, **window):
            if channel.message_encoding == "json":
                yield channel.topic, int(message.log_time), json.loads(message.data)
                continue
            decode = decoders.get(channel.id)
            if decode is None:
                decode = decoders[channel.id] = _protobuf_decoder(channel, schema)
            yield channel.topic, int(message.log_time), proto_dict(decode(message.data))


def _protobuf_decoder(channel: Any, schema: Any) -> Any:
    if channel.message_encoding != "protobuf" or schema is None:
        raise StreamsUnreadable(f"topic {channel.topic!r} is {channel.message_encoding!r}-encoded; the dashboard "
                                "reads JSON and protobuf channels")
    try:
        from mcap_protobuf.decoder import DecoderFactory
    except ImportError as exc:
        raise StreamsUnreadable(f"topic {channel.topic!r} is protobuf-encoded and mcap-protobuf-support is not "
                                "installed (pip install mcap-protobuf-support)") from exc
    decode = DecoderFactory().decoder_for(channel.message_encoding, schema)
    if decode is None:
        raise StreamsUnreadable(f"topic {channel.topic!r} has a {schema.encoding!r} schema, not a protobuf one")
    return decode


def proto_dict(message: Any) -> dict[str, Any]:
    """A decoded protobuf message as plain data: every field (defaults included), times as `{sec, nsec}`."""
    out: dict[str, Any] = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        repeated = getattr(field, "is_repeated", None)
        repeated = bool(repeated) if repeated is not None else field.label == field.LABEL_REPEATED
        if field.message_type is not None:
            if field.message_type.GetOptions().map_entry:
                out[field.name] = {k: _value(v) for k, v in value.items()}
            elif repeated:
                out[field.name] = [_value(v) for v in value]
            else:
                out[field.name] = _value(value)
        elif repeated:
            out[field.name] = list(value)
        elif getattr(field, "has_presence", False) and not message.HasField(field.name):
            out[field.name] = None
        else:
            out[field.name] = value
    return out


def _value(value: Any) -> Any:
    descriptor = getattr(value, "DESCRIPTOR", None)
    if descriptor is None:
        return value
    if descriptor.full_name in _TIME_TYPES:
        return {"sec": int(value.seconds), "nsec": int(value.nanos)}
    return proto_dict(value)
